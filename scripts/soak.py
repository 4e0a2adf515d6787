"""Soak test (issue 15): repeated ``predict`` + online BPDC/IP steps on one reservoir for a while.

Every round: one ``predict`` on the training circle (the test protocol: reset, settle, 256 steps)
and 256 online learning steps (``step(u, target)`` + ``BPDC.step()`` + ``IntrinsicPlasticity.step()``).
Records the process's resident memory (RSS, from /proc/self/statm) and the time per round, and
writes ``soak.csv`` and ``soak.png`` (both curves) to ``--out``. Memory and step time must stay
flat: a leak (a growing trace, cache or autograd graph) shows as a rising RSS curve.

    python scripts/soak.py --minutes 30 --out runs/soak
"""

from __future__ import annotations

import argparse
import csv
import os
import time
from pathlib import Path

import numpy as np
import torch

import torchrc
from torchrc.data import TRAIN_OFFSETS, training_pattern, training_set
from torchrc.data.inputs import as_inputs


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--minutes", type=float, default=30.0)
    p.add_argument("--out", default="runs/soak")
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    ts = training_set()
    u, d = ts.u.float(), ts.d.float()
    net = torchrc.Reservoir.paper(12, 15, 500, seed=0)
    bpdc = torchrc.BPDC(net, lr=0.03, eps=0.002)
    ip = torchrc.IntrinsicPlasticity(net, lr=1e-4, mu=0.1)
    targets = training_pattern()
    offsets = TRAIN_OFFSETS["x-off"]
    u_test = as_inputs(targets, offsets)
    assert u_test.shape[0] == 256
    # preallocated record (a growing list of dicts would itself show as a rising RSS curve)
    rec = np.zeros((400_000, 5))
    k = 0
    t_end = time.monotonic() + 60 * a.minutes
    t0 = time.monotonic()
    net.reset_state(1)
    while time.monotonic() < t_end and k < rec.shape[0]:
        t = time.perf_counter()
        net.predict(targets, offsets)
        t_pred = time.perf_counter() - t
        t = time.perf_counter()
        for i in range(256):
            j = (k * 256 + i) % u.shape[0]
            net.step(u[j], target=d[j])
            bpdc.step()
            ip.step()
        t_learn = (time.perf_counter() - t) / 256
        if not torch.isfinite(net.weight).all():
            raise FloatingPointError(f"weights became non-finite in round {k}")
        rec[k] = (k, time.monotonic() - t0, rss_mb(), 1e3 * t_pred, 1e6 * t_learn)
        k += 1
    keys = ("round", "elapsed_s", "rss_mb", "predict_ms", "learn_step_us")
    rows = [dict(zip(keys, r)) for r in rec[:k].tolist()]
    with open(out / "soak.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(13, 3.4))
    e = [r["elapsed_s"] / 60 for r in rows]
    for axi, key, lab in zip(ax, ("rss_mb", "predict_ms", "learn_step_us"),
                             ("resident memory [MB]", "predict (256 samples) [ms]",
                              "online step + BPDC + IP [us]")):
        axi.plot(e, [r[key] for r in rows], lw=0.6)
        axi.set_xlabel("minutes")
        axi.set_title(lab)
    fig.tight_layout()
    fig.savefig(out / "soak.png", dpi=110)
    n = len(rows)
    first, last = rows[: max(1, n // 10)], rows[-max(1, n // 10):]

    def med(rs, key):
        v = sorted(r[key] for r in rs)
        return v[len(v) // 2]

    print(f"{n} rounds in {rows[-1]['elapsed_s'] / 60:.1f} min; first/last 10 %: "
          f"RSS {med(first, 'rss_mb'):.1f} -> {med(last, 'rss_mb'):.1f} MB, "
          f"predict {med(first, 'predict_ms'):.2f} -> {med(last, 'predict_ms'):.2f} ms, "
          f"learn step {med(first, 'learn_step_us'):.1f} -> {med(last, 'learn_step_us'):.1f} us")


if __name__ == "__main__":
    main()
