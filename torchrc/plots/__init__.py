"""Figures (matplotlib, headless Agg backend)."""

import matplotlib

matplotlib.use("Agg")

from torchrc.plots.postures import draw_postures  # noqa: E402

__all__ = ["draw_postures"]
