"""The Python-side floor of a per-call tensor API on this machine.

A batch-1 call such as ``WholeBodyController.step`` or ``Reservoir.step(..., learn=)`` spends
most of its time outside its compiled kernel: every tensor attribute it reads to decide that its
fast lane applies (dtype, device, gradient, negative bit, layout, shape), every tensor object it
makes for a result, every Python call. This times those single operations with ``timeit``
(min over rounds, ns per operation) next to two anchors in the same run: ``pass`` and a call of
an empty Python function. Read a lane's overhead as a count of these operations.

    python scripts/bench_tensor_floor.py            # 9 rounds of 50 000
    python scripts/bench_tensor_floor.py --json floor.json

Shared machines: record ``uptime``'s load average next to the numbers (printed at the end).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import timeit

import numpy as np
import torch

#: (label, statement): the anchors first
OPS = [
    ("pass (anchor)", "pass"),
    ("call of an empty Python function (anchor)", "f()"),
    ("t.dtype is float64", "q.dtype is T64"),
    ("t.is_cpu", "q.is_cpu"),
    ("t.requires_grad", "q.requires_grad"),
    ("t.is_neg()", "q.is_neg()"),
    ("t.is_contiguous()", "q.is_contiguous()"),
    ("t.shape", "q.shape"),
    ("B, n = t.shape", "B, n = q.shape"),
    ("x.shape != (1, 2, 3)", "x.shape != (1, 2, 3)"),
    ("x.stride()", "x.stride()"),
    ("x.numel()", "x.numel()"),
    ("t.data_ptr()", "q.data_ptr()"),
    ("t._version", "q._version"),
    ("type(t) is torch.Tensor", "type(q) is Tensor"),
    ("t.data (a new alias tensor)", "q.data"),
    ("torch.empty_like(t) (15 floats)", "empty_like(o)"),
    ("torch.from_numpy(np.empty(15))", "from_numpy(npe(15))"),
    ("hash(t) (a dict key)", "hash(q)"),
    ("sys.getrefcount(t)", "getrefcount(q)"),
]


def measure(rounds: int, number: int) -> dict[str, float]:
    """ns per operation (min over ``rounds`` of ``number``) of each of ``OPS``."""
    torch.set_num_threads(1)
    g = {"q": torch.zeros(1, 12, dtype=torch.float64),
         "x": torch.zeros(1, 2, 3, dtype=torch.float64),
         "o": torch.zeros(15, dtype=torch.float32), "T64": torch.float64,
         "Tensor": torch.Tensor, "empty_like": torch.empty_like,
         "from_numpy": torch.from_numpy, "npe": np.empty, "getrefcount": sys.getrefcount}
    exec("def f():\n    pass", g)
    return {label: min(timeit.repeat(stmt, globals=g, number=number, repeat=rounds))
            / number * 1e9 for label, stmt in OPS}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--number", type=int, default=50_000)
    ap.add_argument("--json", help="also write the results here")
    args = ap.parse_args()
    load0 = os.getloadavg()[0]
    res = measure(args.rounds, args.number)
    width = max(map(len, res))
    print(f"{'operation':{width}s}  ns (min)")
    for label, ns in res.items():
        print(f"{label:{width}s}  {ns:8.1f}")
    load1 = os.getloadavg()[0]
    print(f"torch {torch.__version__}; load average before {load0:.2f}, after {load1:.2f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"ns": res, "torch": torch.__version__, "load": [load0, load1]}, fh,
                      indent=1)


if __name__ == "__main__":
    main()
