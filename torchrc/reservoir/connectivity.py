"""Connectivity of the reservoir network (Table I) and drawing one network from a generator.

Blocks are named ``<pre>_<post>``; "sparseness" is the fraction of present connections, chosen as
exactly ``round(p * rows * cols)`` connections per block, uniformly at random; weights are uniform
in ``[-range, range]``::

    block                 sparseness  init range
    input->reservoir      0.2         0.1
    input->output         1.0         0.1
    reservoir->reservoir  0.02        0.02
    reservoir->output     0.2         0.1
    output->reservoir     0.2         0.1
    output->output        0.0         (0.1)   not in Table I: absent by default

Weight layout of one network (``P = R + N`` presynaptic units: inputs, the ``O`` outputs, the
``M`` reservoir neurons): rows into the outputs ``(O, P)`` and rows into the reservoir ``(M, P)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import torch

__all__ = [
    "CONNECTIONS",
    "TABLE_I_INIT_RANGE",
    "TABLE_I_SPARSENESS",
    "SeedLike",
    "as_generator",
    "draw_network",
    "merge_table",
]

#: Names of the connection blocks, in the order they are drawn from the generator.
CONNECTIONS = (
    "input_output",
    "output_output",
    "reservoir_output",
    "input_reservoir",
    "output_reservoir",
    "reservoir_reservoir",
)

#: Fraction of present connections per block (Table I); output->output is not in Table I: absent.
TABLE_I_SPARSENESS = {
    "input_reservoir": 0.2,
    "input_output": 1.0,
    "reservoir_reservoir": 0.02,
    "reservoir_output": 0.2,
    "output_reservoir": 0.2,
    "output_output": 0.0,
}

#: Half-width of the uniform weight initialisation per block (Table I; output->output: our choice).
TABLE_I_INIT_RANGE = {
    "input_reservoir": 0.1,
    "input_output": 0.1,
    "reservoir_reservoir": 0.02,
    "reservoir_output": 0.1,
    "output_reservoir": 0.1,
    "output_output": 0.1,
}

SeedLike = int | torch.Generator


def as_generator(seed: SeedLike) -> torch.Generator:
    """``seed`` itself if it is a ``torch.Generator``, else a new generator seeded with it.

    Parameters
    ----------
    seed : SeedLike
        An int or a ``torch.Generator``.

    Returns
    -------
    torch.Generator
        The generator.

    Raises
    ------
    TypeError
        ``seed`` is neither (a bool or a float included).
    """
    if isinstance(seed, torch.Generator):
        return seed
    if isinstance(seed, (bool, float)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an int or a torch.Generator, got {seed!r}")
    return torch.Generator().manual_seed(int(seed))


def merge_table(name: str, given: Mapping | None, defaults: Mapping, lo: float, hi: float) -> dict:
    """``defaults`` updated with the per-block overrides ``given``.

    Parameters
    ----------
    name : str
        The table's name, for messages (``"sparseness"``, ``"init_range"``).
    given : Mapping or None
        Overrides, block name -> value.
    defaults : Mapping
        The full table, block name -> value.
    lo : float
        Smallest allowed value.
    hi : float
        Largest allowed value.

    Returns
    -------
    dict
        The merged table.

    Raises
    ------
    ValueError
        An unknown block, or a value not finite or outside ``[lo, hi]`` (an infinite or NaN
        init range would make the network NaN).
    """
    out = dict(defaults)
    for key, val in dict(given or {}).items():
        if key not in defaults:
            raise ValueError(f"unknown {name} key {key!r}; expected one of {sorted(defaults)}")
        val = float(val)
        if not (lo <= val <= hi) or math.isinf(val):
            raise ValueError(f"{name}[{key!r}] must be finite and lie in [{lo}, {hi}], got {val}")
        out[key] = val
    return out


def draw_network(
    g: torch.Generator,
    n_inputs: int,
    n_outputs: int,
    n_reservoir: int,
    sparseness: Mapping[str, float],
    init_range: Mapping[str, float],
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Masks and initial weights of one network, drawn from ``g``.

    In the fixed order of ``CONNECTIONS``, per block: a random permutation picks the present
    connections, then a uniform draw in ``[-init_range, init_range]`` gives every weight of the
    block; absent ones are zeroed.

    Parameters
    ----------
    g : torch.Generator
        The random source.
    n_inputs : int
        ``R``.
    n_outputs : int
        ``O``.
    n_reservoir : int
        ``M``.
    sparseness : Mapping[str, float]
        Fraction of present connections per block (keys of ``CONNECTIONS``).
    init_range : Mapping[str, float]
        Half-width of the uniform weight draw per block.

    Returns
    -------
    w_out : torch.Tensor
        ``(O, P)`` float64.
    w_res : torch.Tensor
        ``(M, P)`` float64.
    m_out : torch.Tensor
        ``(O, P)`` bool.
    m_res : torch.Tensor
        ``(M, P)`` bool.
    """
    R, O, M = n_inputs, n_outputs, n_reservoir
    rows = {"output": O, "reservoir": M}
    cols = {
        "input": slice(0, R),
        "output": slice(R, R + O),
        "reservoir": slice(R + O, R + O + M),
    }
    P = R + O + M
    w = {
        "output": torch.zeros(O, P, dtype=torch.float64),
        "reservoir": torch.zeros(M, P, dtype=torch.float64),
    }
    m = {
        "output": torch.zeros(O, P, dtype=torch.bool),
        "reservoir": torch.zeros(M, P, dtype=torch.bool),
    }
    for name in CONNECTIONS:
        pre, post = name.split("_")
        n_rows, sl = rows[post], cols[pre]
        n_cols = sl.stop - sl.start
        n = n_rows * n_cols
        n_on = round(sparseness[name] * n)
        mask = torch.zeros(n, dtype=torch.bool)
        mask[torch.randperm(n, generator=g)[:n_on]] = True
        mask = mask.view(n_rows, n_cols)
        val = (
            torch.rand(n_rows, n_cols, generator=g, dtype=torch.float64) * 2 - 1
        ) * init_range[name]
        m[post][:, sl] = mask
        w[post][:, sl] = val * mask
    return w["output"], w["reservoir"], m["output"], m["reservoir"]
