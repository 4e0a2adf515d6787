"""The named summaries of sweep rows, defined once: what "r ≤ 15", "tool 15", "Table II tests" mean.

Rows come from ``torchrc.eval.sweeps.evaluate`` (one per model, sweep, parameter, offset, seed).
Statistics follow one rule throughout: for each seed, average the selected rows' eq. (6) errors;
then report mean ± std over seeds (``seed_stat``). "worst" is the maximum over the selected
(parameter, offset) points of the seed-mean error (``worst``).

A ``Summary`` selects rows of some sweeps and a parameter range; the report, the TensorBoard
``summary/*`` scalars and the ablation table all use the ones below. The parameter grids are
2, 4, …, 20 cm (spatial) and 0, 1, …, 15 cm (tool), so "≤ 15 cm" is r ∈ {2, …, 14} cm and "≤ 10 cm"
is length ∈ {0, …, 10} cm; a point counts as equal within ``TOL`` (1e-9 m).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable, Collection, Iterable
from dataclasses import dataclass

import numpy as np

__all__ = ["TOL", "Summary", "at_most", "equal_to", "select", "seed_stat", "worst", "SPATIAL_LE_15",
           "SPATIAL_20", "TOOL_LE_10", "TOOL_15", "TESTS", "TEST_CIRCLE", "TEST_LINE",
           "TEST_STATIC", "HELDOUT_SHAPES", "HELDOUT_OFFSETS", "TRAIN", "TEST_SWEEPS"]

#: Tolerance (m) of every parameter comparison.
TOL = 1e-9
#: The Table II test sweeps, in report order.
TEST_SWEEPS = ("test-circle", "test-line", "test-static")

#: A parameter selection: a predicate ``p -> bool`` or a collection of values.
Params = Callable[[float], bool] | Collection[float]


def at_most(limit: float) -> Callable[[float], bool]:
    """The parameter predicate p ≤ limit (within ``TOL``).

    Parameters
    ----------
    limit : float
        The largest parameter kept (m).

    Returns
    -------
    callable
        ``p -> bool``.
    """
    return lambda p: p <= limit + TOL


def equal_to(value: float) -> Callable[[float], bool]:
    """The parameter predicate p = value (within ``TOL``).

    Parameters
    ----------
    value : float
        The parameter kept (m).

    Returns
    -------
    callable
        ``p -> bool``.
    """
    return lambda p: abs(p - value) < TOL


def select(rows: Iterable[dict], model: str, sweep: str, params: Params | None = None,
           offsets: Collection[str] | None = None) -> list[dict]:
    """The rows of one model and sweep.

    Parameters
    ----------
    rows : iterable of dict
        Sweep rows (``torchrc.eval.sweeps.evaluate``).
    model : str
        The rows' ``model``.
    sweep : str
        The rows' ``sweep``.
    params : callable or collection of float, optional
        A predicate on ``parameter`` or the values to keep (within ``TOL``).
    offsets : collection of str, optional
        The offset names to keep.

    Returns
    -------
    list of dict
        The selected rows, in order.
    """
    out = []
    for r in rows:
        if r["model"] != model or r["sweep"] != sweep:
            continue
        p = r["parameter"]
        if params is not None:
            ok = params(p) if callable(params) else any(abs(p - v) < TOL for v in params)
            if not ok:
                continue
        if offsets is not None and r["offset"] not in offsets:
            continue
        out.append(r)
    return out


def seed_stat(rows: Iterable[dict], key: str = "error") -> tuple[float, float, int]:
    """The mean over rows per seed, then its mean and std over seeds.

    Parameters
    ----------
    rows : iterable of dict
        Selected rows.
    key : str, default "error"
        The column to average.

    Returns
    -------
    tuple of (float, float, int)
        ``(mean, std, n_seeds)``; ``(nan, nan, 0)`` if empty; std is nan for a single seed (an
        ensemble, the controller).
    """
    per = defaultdict(list)
    for r in rows:
        per[r["seed"]].append(r[key])
    if not per:
        return math.nan, math.nan, 0
    vals = np.array([np.mean(v) for v in per.values()])
    std = float(vals.std()) if len(vals) > 1 else math.nan  # one seed: no spread to report
    return float(vals.mean()), std, len(vals)


def worst(rows: Iterable[dict], key: str = "error") -> float:
    """The max over (parameter, offset) points of the seed-mean error.

    Parameters
    ----------
    rows : iterable of dict
        Selected rows.
    key : str, default "error"
        The column.

    Returns
    -------
    float
        The worst point's mean; nan if empty.
    """
    pts = defaultdict(list)
    for r in rows:
        pts[(r["parameter"], r["offset"])].append(r[key])
    return max((float(np.mean(v)) for v in pts.values()), default=math.nan)


@dataclass(frozen=True)
class Summary:
    """A named selection of sweep rows.

    Parameters
    ----------
    name : str
        Short label (``"spatial r ≤ 15"``).
    key : str
        TensorBoard tag suffix (``summary/<key>``).
    sweeps : tuple of str
        The sweeps whose rows it pools, in this order.
    params : callable or collection of float, optional
        Parameter selection (as ``select``); ``None`` keeps every parameter.
    """

    name: str
    key: str
    sweeps: tuple[str, ...]
    params: object = None

    def rows(self, rows: Iterable[dict], model: str) -> list[dict]:
        """The selected rows of ``model``.

        Parameters
        ----------
        rows : iterable of dict
            Sweep rows.
        model : str
            The model's name.

        Returns
        -------
        list of dict
            Sweep by sweep, each in row order.
        """
        return [r for s in self.sweeps for r in select(rows, model, s, self.params)]

    def stat(self, rows: Iterable[dict], model: str) -> tuple[float, float, int]:
        """``(mean, std, n_seeds)`` of the selected rows (``seed_stat``).

        Parameters
        ----------
        rows : iterable of dict
            Sweep rows.
        model : str
            The model's name.

        Returns
        -------
        tuple of (float, float, int)
            As ``seed_stat``.
        """
        return seed_stat(self.rows(rows, model))

    def worst(self, rows: Iterable[dict], model: str) -> float:
        """The worst (parameter, offset) point's seed-mean error (``worst``).

        Parameters
        ----------
        rows : iterable of dict
            Sweep rows.
        model : str
            The model's name.

        Returns
        -------
        float
            As ``worst``.
        """
        return worst(self.rows(rows, model))


SPATIAL_LE_15 = Summary("spatial r ≤ 15", "spatial_r_le_15cm", ("spatial",), at_most(0.15))
SPATIAL_20 = Summary("spatial r = 20", "spatial_r_20cm", ("spatial",), equal_to(0.20))
TOOL_LE_10 = Summary("tool ≤ 10", "tool_le_10cm", ("tool",), at_most(0.10))
TOOL_15 = Summary("tool 15", "tool_15cm", ("tool",), equal_to(0.15))
TESTS = Summary("Table II tests", "tests", TEST_SWEEPS)
TEST_CIRCLE = Summary("Table II tests, circle", "test_circle", ("test-circle",))
TEST_LINE = Summary("Table II tests, line", "test_line", ("test-line",))
TEST_STATIC = Summary("Table II tests, static", "test_static", ("test-static",))
HELDOUT_SHAPES = Summary("held-out shapes", "heldout_shapes", ("heldout-shape",))
HELDOUT_OFFSETS = Summary("held-out offsets", "heldout_offsets", ("heldout-offset",))
TRAIN = Summary("train", "train", ("train",))
