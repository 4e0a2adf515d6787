"""Goal-babbling experiment (issue 14): curves, checkpoints, consistency, sweeps, figure.

    python scripts/babbling_experiment.py --out runs/babbling            # everything
    python scripts/babbling_experiment.py --out runs/babbling --runs reservoir --no-sweeps

Runs (each under ``lightning.Trainer`` with TensorBoard, like ``torchrc fit --config babbling``):

* ``reservoir``: the babbling reservoir (BPDC + IP), the config's defaults;
* ``mlp``: the babbling MLP peer on the same (seeded) goal/noise stream;
* ``reservoir-unreachable``: the reservoir with 20 % of the goal paths out of reach
  (``-noreject``: without ``reject_distance``; ``mlp-unreachable``: the MLP);
* ``reservoir-peer``: the reservoir again, with a passive MLP peer trained on exactly its weighted
  observations (``peer_curve``).

For each: eq. (6) on the training pattern with the four training offsets every ``--eval-every``
postures (``curve.json``), wall time, fraction of executed postures with a joint on a limit,
the checkpoint ``<run>.ckpt`` (``torchrc.load_model``), the consistency of ``predict`` on smooth
paths (largest joint-space step between consecutive targets, beside the analytic controller's on
the same path -- the controller is used here for evaluation only), and, unless ``--no-sweeps``,
``torchrc sweep --ckpt`` on it (``sweep-<run>/rows.csv``). With ``--supervised`` the default
preset ``torchrc fit --config reservoir`` is trained too, for the reference line and its sweeps.
Writes ``summary.json``, ``summary.md`` and ``docs``-ready ``babbling_curve.png`` in ``--out``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import torch

RUNS = {
    "reservoir": dict(learner="reservoir"),
    "mlp": dict(learner="mlp"),
    "reservoir-unreachable": dict(learner="reservoir", unreachable=0.2),
    "reservoir-unreachable-noreject": dict(learner="reservoir", unreachable=0.2,
                                           reject_distance=None),
    "mlp-unreachable": dict(learner="mlp", unreachable=0.2),
    # the reservoir babbles; a passive MLP learns from exactly its weighted observations
    "reservoir-peer": dict(learner="reservoir", peer=True),
}


def run_babbling(name, kw, out: Path, postures: int, eval_every: int, seed: int) -> dict:
    import lightning as L
    from lightning.pytorch.loggers import TensorBoardLogger

    from torchrc.babbling import BabblingTicks, GoalBabbling

    chunk, per_epoch = 500, 10
    epochs = max(1, postures // (chunk * per_epoch))
    m = GoalBabbling(seed=seed, chunk=chunk, eval_every=max(1, eval_every // chunk), **kw)
    trainer = L.Trainer(max_epochs=epochs, default_root_dir=out, enable_progress_bar=False,
                        enable_model_summary=False, enable_checkpointing=False, log_every_n_steps=1,
                        logger=TensorBoardLogger(str(out / "tb"), name=name))
    before = m.training_error()
    t0 = time.perf_counter()
    trainer.fit(m, datamodule=BabblingTicks(per_epoch))
    wall = time.perf_counter() - t0
    ckpt = out / f"{name}.ckpt"
    trainer.save_checkpoint(ckpt, weights_only=False)
    errs = m.training_error()
    curve = [(0, sum(before.values()) / 4)] + list(m.curve)
    below = next((n for n, e in curve if e <= 0.02), None)
    hist = m.history
    extra = {}
    if m.peer is not None:
        perr = m.peer_training_error()
        extra = dict(peer_curve=[(0, sum(before.values()) / 4)] + list(m.peer_curve), peer_final=perr,
                     peer_final_mean=sum(perr.values()) / 4)
    return dict(**extra, name=name, kwargs=kw, postures=int(m.postures), wall_s=wall, ckpt=str(ckpt),
                curve=curve, final=errs, final_mean=sum(errs.values()) / 4,
                first_below_2cm=below, best=min(e for _, e in curve),
                at_limit=sum(h["at_limit"] for h in hist) / len(hist),
                goal_error_last=sum(h["goal_error"] for h in hist[-10:]) / 10)


def consistency(ckpt: str) -> dict:
    """Largest joint-space step of predict between consecutive targets of smooth paths, and the
    controller's on the same paths (evaluation only)."""
    import torchrc
    from torchrc.data import LINE_END, LINE_START, TRAIN_OFFSETS, circle, ground_truth, line

    model = torchrc.load_model(ckpt)
    robot = torchrc.load_robot("asimo")
    paths = {"training pattern (default)": (torchrc.data.training_pattern(), TRAIN_OFFSETS["default"]),
             "circle r=10cm (x-off)": (circle(0.10, n=100), TRAIN_OFFSETS["x-off"]),
             "line (Fig. 2b, z-off)": (line(LINE_START, LINE_END, 50), TRAIN_OFFSETS["z-off"])}
    out = {}
    for label, (t, o) in paths.items():
        q = model.predict(t, o).double()
        gt = ground_truth(t, o)
        step = lambda a: float((a[1:] - a[:-1]).norm(dim=-1).max())  # noqa: E731
        jstep = lambda a: float((a[1:] - a[:-1]).abs().max())  # noqa: E731
        out[label] = dict(max_step=step(q), max_joint_step=jstep(q), controller_max_step=step(gt),
                          controller_max_joint_step=jstep(gt),
                          within_limits=bool(robot.within_limits(q, tol=1e-6).all()),
                          error=torchrc.tool_tip_error(robot, q, t, o),
                          joint_rms_vs_controller=float((q - gt).square().mean().sqrt()))
    return out


def sweep(ckpt: str, out: Path, name: str) -> dict:
    d = out / f"sweep-{name}"
    subprocess.run([sys.executable, "-m", "torchrc.cli", "sweep", "--ckpt", ckpt, "--out", str(d),
                    "--name", name], check=True)
    return summarize_rows(d / "rows.csv", name)


def summarize_rows(path: Path, name: str) -> dict:
    rows = [r for r in csv.DictReader(open(path)) if r["model"] == name]

    def mean(sel):
        v = [float(r["error"]) for r in sel]
        return sum(v) / len(v) if v else math.nan

    p = lambda r: float(r["parameter"])  # noqa: E731
    by = lambda s: [r for r in rows if r["sweep"] == s]  # noqa: E731
    return {
        "train": mean(by("train")),
        "spatial r<=14cm": mean([r for r in by("spatial") if p(r) <= 0.14 + 1e-9]),
        "spatial r=20cm": mean([r for r in by("spatial") if abs(p(r) - 0.20) < 1e-9]),
        "tool <=10cm": mean([r for r in by("tool") if p(r) <= 0.10 + 1e-9]),
        "tool 15cm": mean([r for r in by("tool") if abs(p(r) - 0.15) < 1e-9]),
        "Table II tests": mean(by("test-circle") + by("test-line") + by("test-static")),
        "held-out shapes": mean(by("heldout-shape")),
        "held-out offsets": mean(by("heldout-offset")),
    }


def supervised(out: Path) -> dict:
    """``torchrc fit --config reservoir`` (the controller-supervised default preset)."""
    import torchrc

    d = out / "supervised"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "torchrc.cli", "fit", "--config", "reservoir",
                    "--trainer.default_root_dir", str(d), "--trainer.enable_progress_bar", "false"],
                   check=True)
    wall = time.perf_counter() - t0
    ckpt = sorted(d.rglob("*.ckpt"))[-1]
    model = torchrc.load_model(ckpt)
    robot = torchrc.load_robot("asimo")
    p = torchrc.data.training_pattern()
    errs = {k: torchrc.tool_tip_error(robot, model.predict(p, o), p, o)
            for k, o in torchrc.data.TRAIN_OFFSETS.items()}
    return dict(ckpt=str(ckpt), wall_s=wall, final=errs, final_mean=sum(errs.values()) / 4,
                samples=1024, learning_steps=15 * 5 * 1024)


def figure(results: list[dict], ref: float | None, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for r in results:
        n, e = zip(*r["curve"])
        if "peer_curve" in r:  # its own curve is the learner's run without peer, bit for bit
            n, e = zip(*r["peer_curve"])
            ax.plot(n, [100 * v for v in e], ls="--",
                    label=f"passive MLP on the {r['name'].split('-')[0]}'s observations")
            continue
        ax.plot(n, [100 * v for v in e], label=f"babbling {r['name']}")
    if ref is not None:
        ax.axhline(100 * ref, color="k", ls="--", lw=1,
                   label=f"controller-supervised preset ({100 * ref:.2f} cm)")
    ax.axhline(2.0, color="r", ls=":", lw=1, label="target 2 cm")
    ax.set_yscale("log")
    ax.set_xlabel("executed postures")
    ax.set_ylabel("eq. (6) error on the training pattern [cm]")
    ax.set_title("Goal babbling: error vs executed postures (4 training offsets)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="runs/babbling")
    ap.add_argument("--runs", default=",".join(RUNS))
    ap.add_argument("--postures", type=int, default=100_000)
    ap.add_argument("--eval-every", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-sweeps", action="store_true")
    ap.add_argument("--supervised", action="store_true")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a GoalBabbling argument for every run (YAML value), e.g. "
                         "--set noise=0.03 --set bpdc_lr=[0.25,0.01] --set reject_distance=null")
    args = ap.parse_args(argv)
    import yaml

    overrides = {}
    for item in args.set:
        key, sep, val = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"--set expects KEY=VALUE, got {item!r}")
        overrides[key] = yaml.safe_load(val)
    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "summary.json"  # runs of earlier calls are kept (re-running one replaces it)
    summary = json.loads(path.read_text()) if path.is_file() else {"runs": {}}
    summary["args"] = vars(args)
    new = []
    for name in [s.strip() for s in args.runs.split(",") if s.strip()]:
        if name not in RUNS:
            raise SystemExit(f"unknown run {name!r}; known: {sorted(RUNS)}")
        r = run_babbling(name, {**RUNS[name], **overrides}, out, args.postures, args.eval_every,
                         args.seed)
        r["consistency"] = consistency(r["ckpt"])
        print(f"{name}: {r['final_mean'] * 100:.2f} cm after {r['postures']} postures, "
              f"< 2 cm first at {r['first_below_2cm']}, wall {r['wall_s']:.1f} s", flush=True)
        summary["runs"][name] = r
        new.append(r)
        path.write_text(json.dumps(summary, indent=1))
    if args.supervised:
        s = supervised(out)
        s["consistency"] = consistency(s["ckpt"])
        summary["supervised"] = s
    if not args.no_sweeps:
        for r in new:
            r["sweeps"] = sweep(r["ckpt"], out, r["name"])
        if args.supervised:
            summary["supervised"]["sweeps"] = sweep(summary["supervised"]["ckpt"], out, "supervised")
    path.write_text(json.dumps(summary, indent=1))
    ref = summary.get("supervised", {}).get("final_mean")
    figure([summary["runs"][k] for k in RUNS if k in summary["runs"]], ref,
           out / "babbling_curve.png")
    print(json.dumps({k: {kk: v[kk] for kk in ("final_mean", "first_below_2cm", "wall_s")}
                      for k, v in summary["runs"].items()}, indent=1))


if __name__ == "__main__":
    main()
