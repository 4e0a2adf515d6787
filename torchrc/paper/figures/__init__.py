"""Figures (matplotlib, headless Agg backend)."""

import matplotlib

matplotlib.use("Agg")

from torchrc.paper.figures.postures import draw_postures  # noqa: E402

__all__ = ["draw_postures"]
