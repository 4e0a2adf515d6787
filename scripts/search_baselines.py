"""Small hyper-parameter search for the baselines, on the *training* data only.

    python scripts/search_baselines.py {mlp,rnn,esn} [--epochs N] [--seeds 0 1 2]
                                       [--grid hidden_size=128,256 --grid lr=0.003]

Protocol (the same for the three baselines):

* data: ``torchrc.data.training_set()`` -- the paper's 1024 samples, 4 training offsets x 256;
* hold-out: the last ``HOLD`` = 32 samples (12.5 %) of every offset's 256-sample segment; the
  models train on the first 224 of each (896 samples, served like ``PaperData``: in time order for
  "sequence" mode, shuffled batches for "samples" mode). The test sweeps are never touched;
* score: eq. (6) tool-tip error (m) on the held-out samples, predicted the way the sweeps predict
  a new motion: each 32-sample held-out chunk runs through ``predict`` on its own (reset, settle on
  its first sample, one step per sample), so a recurrent model's start-up transient counts;
* the best mean score over the seeds wins; it becomes the YAML default.

Prints one markdown table row per setting (score, training tool-tip error, fit time).
"""

from __future__ import annotations

import argparse
import ast
import itertools
import logging
import time
import warnings

import lightning as L
import torch
from torch.utils.data import DataLoader, TensorDataset

import torchrc.data
from torchrc.data.inputs import split_inputs
from torchrc.robot.metrics import tool_tip_distances

HOLD = 32

GRIDS = {
    "mlp": dict(hidden=[(64, 64), (128, 128), (256, 256)], activation=["tanh", "silu"],
                lr=[3e-3, 1e-2]),
    "rnn": dict(hidden_size=[32, 64, 128], window=[16, 32, 64], lr=[3e-3]),
    "esn": dict(ridge=[1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0], feedback_noise=[0.0, 0.003, 0.01, 0.03],
                input_encoding=["standard", "identity"]),
}
EPOCHS = {"mlp": 100, "rnn": 150, "esn": 1}


class _Data(L.LightningDataModule):
    """(u, d) served like ``PaperData``: one time-ordered batch, or shuffled batches of 32."""

    def __init__(self, u, d, mode):
        super().__init__()
        self.u, self.d, self.mode = u.float(), d.float(), mode

    def train_dataloader(self):
        if self.mode == "sequence":
            return DataLoader([(self.u, self.d)], batch_size=None)
        return DataLoader(TensorDataset(self.u, self.d), batch_size=32, shuffle=True,
                          generator=torch.Generator().manual_seed(0))


def make(kind: str, seed: int, **kw):
    if kind == "mlp":
        from torchrc.baselines.mlp import MLPIK
        return MLPIK(seed=seed, **kw), "samples"
    if kind == "rnn":
        from torchrc.baselines.rnn import RNNIK
        kw.setdefault("batch_windows", max(1, 128 // kw.get("window", 32)))  # ~128 samples per step
        return RNNIK(seed=seed, **kw), "sequence"
    from torchrc.baselines.esn import ESNIK
    return ESNIK(seed=seed, **kw), "sequence"


def holdout_score(model, u, n: int) -> float:
    """Eq. (6) on the held-out tails, each run through ``predict`` on its own (reset, settle)."""
    errs = []
    for k in range(n - HOLD, len(u), n):
        targets, offsets = split_inputs(u[k : k + HOLD])
        q = model.predict(targets, offsets)
        errs.append(tool_tip_distances(model.robot, q, targets, offsets).mean())
    return float(torch.stack(errs).mean())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("kind", choices=sorted(GRIDS))
    ap.add_argument("--epochs", type=int, default=None)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2",
                    help="replace one axis of the default grid (values parsed as Python literals)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    warnings.filterwarnings("ignore")
    logging.getLogger("lightning.pytorch").setLevel(logging.ERROR)

    ts = torchrc.data.training_set()
    n = ts.segment_length
    train = torch.cat([torch.arange(k, k + n - HOLD) for k in range(0, len(ts.u), n)])
    u, d = ts.u.float(), ts.d.float()
    epochs = args.epochs or EPOCHS[args.kind]
    grid = dict(GRIDS[args.kind])
    for item in args.grid:
        key, _, vals = item.partition("=")
        grid[key] = [ast.literal_eval(v) for v in vals.split(";" if "(" in vals else ",")]
    keys = list(grid)
    print(f"| {' | '.join(keys)} | hold-out err (mm) | train err (mm) | fit (s) |")
    print("|" + "---|" * (len(keys) + 3))
    results = []
    for values in itertools.product(*grid.values()):
        kw = dict(zip(keys, values))
        scores, tips, times = [], [], []
        for seed in args.seeds:
            model, mode = make(args.kind, seed, **kw)
            trainer = L.Trainer(max_epochs=epochs, enable_checkpointing=False, logger=False,
                                enable_progress_bar=False, enable_model_summary=False,
                                accelerator="cpu", devices=1)
            t0 = time.perf_counter()
            trainer.fit(model, datamodule=_Data(u[train], d[train], mode))
            times.append(time.perf_counter() - t0)
            tips.append(float(trainer.callback_metrics["train/tool_tip_error"]))
            scores.append(holdout_score(model, u, n))
        s = sum(scores) / len(scores)
        results.append((s, kw))
        print(f"| {' | '.join(str(v) for v in values)} | {s * 1e3:.2f} | "
              f"{sum(tips) / len(tips) * 1e3:.2f} | {sum(times) / len(times):.1f} |", flush=True)
    best = min(results, key=lambda r: r[0])
    print(f"\nbest ({args.kind}, {epochs} epochs, seeds {args.seeds}): {best[1]}  "
          f"hold-out {best[0] * 1e3:.2f} mm")


if __name__ == "__main__":
    main()
