"""Issue 12 speed: the hybrid solver (learned guess + controller steps) against the controller.

Rows (each with its anchor measured in the same run; float64 robot, 1 thread). ``HybridIK``
uses its default controller (``backend="auto"``: the whole refinement in one native (numba) call
on the CPU). The controller anchors are given twice: with its default
backend (``"torch"``, the reference that produced the paper's ground truth) and with
``backend="native"`` (the same fast route HybridIK uses), so the ratio of the learned guess alone
is visible too.

* tracking at batch 1, per sample: one network step + refinement to <= 1 mm
  (``ReservoirAdapter`` with learning off: the control-loop path), against
  ``WholeBodyController.track`` (10 substeps per sample) on the same trajectory, and
  ``HybridIK(None)`` warm-started from the previous sample;
* a single cold ``solve`` (the network's reset + 30 settling steps + refinement to <= 1 mm), against
  ``WholeBodyController.solve(tol=1 mm)`` from the default posture, with the accuracy of both;
* batched: a 1024-sample trajectory in one ``track`` (feed-forward over the sequence, refinement
  batched over the samples), against ``WholeBodyController.solve`` on the 1024 targets as a batch.

    python scripts/bench_hybrid.py [--ckpt R.ckpt]     (also run by scripts/bench.py)

Without ``--ckpt`` the default reservoir preset is trained first (15 epochs, about a minute).
"""

from __future__ import annotations

import torchrc
from torchrc.eval.speed import hybrid_speed


def trained_reservoir(epochs: int = 15):
    """The default preset, trained here (``torchrc fit --config reservoir`` without logging)."""
    from torchrc.training import build

    cli = build("reservoir", ["--trainer.max_epochs", str(epochs), "--trainer.callbacks=[]"],
                trainer_defaults={
        "logger": False, "enable_checkpointing": False, "enable_progress_bar": False,
        "callbacks": []})
    cli.trainer.fit(cli.model, cli.datamodule)
    return cli.model.eval()


def measure(model=None, robot=None, row=None) -> list[tuple]:
    """:func:`torchrc.eval.speed.hybrid_speed` (training the default preset if no model)."""
    return hybrid_speed(model or trained_reservoir(), robot or torchrc.load_robot("asimo"), row)


def main(argv=None) -> None:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ckpt", default=None, help="a reservoir checkpoint (default: train one)")
    a = ap.parse_args(argv)
    model = torchrc.load_model(a.ckpt) if a.ckpt else None
    rows = measure(model)
    print("| measure | ours | anchor (same run) | anchor | speed-up of ours | target |")
    print("|---|---:|---|---:|---:|---|")
    for m, ours, an, a_, target in rows:
        print(f"| {m} | {ours:.1f} | {an} | {a_:.1f} | {a_ / ours:.1f}x | {target} |")


if __name__ == "__main__":
    main()
