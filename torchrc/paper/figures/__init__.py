"""Figures (matplotlib). Importing this package leaves matplotlib's backend alone; the ``torchrc``
command draws headless (``MPLBACKEND=Agg`` unless set)."""

from torchrc.paper.figures.postures import draw_postures

__all__ = ["draw_postures"]
