"""Issue 12 §4: feedback-error learning — the network keeps learning while the hybrid loop works.

Two cases the network was never trained on (checked reachable with the controller first):
``tool20x`` — the training pattern with the right tool 20 cm along x (offset (0.20, 0, 0)), and
``circle20`` — right-hand circles of r = 20 cm (default offset). For each, the hybrid loop
(``HybridIK(model, robot, steps=3)``) runs ``--revs`` revolutions (256 samples each) with
``adapt=True``: the reservoir learns by BPDC from its own refined answers
(:class:`torchrc.hybrid.ReservoirAdapter`), the GRU peer by one Adam step per sample on the same
teacher (:class:`torchrc.hybrid.GradientAdapter`). Optionally (``--rehearsal``) a second state copy
rehearses the training pattern with the four training offsets — inputs only, the teacher is again
the refined answer (no controller data). ``--protect`` makes the reservoir keep the training
pattern with the four training offsets by their presynaptic second moment (inputs only, run once
through the network, :func:`torchrc.hybrid.skill_moment`): with ``--readout rls`` the output rows
learn by recursive least squares with that moment as prior (:class:`torchrc.optim.ReadoutRLS`),
with ``--readout bpdc`` every BPDC update is projected away from it (OWM, ``--owm-alpha``).

Reported per run: the feed-forward error (eq. 6, before refinement) per revolution, ``predict``
on the case before/after, and the four training offsets on the training pattern before/after
(forgetting). Writes ``<out>/adaptation.csv``, ``<out>/adaptation.md``, ``<out>/adaptation.png``
and TensorBoard runs ``<out>/tb/<model>-<case>`` (tag ``adapt/feed_forward_error``, step = sample).

    python scripts/hybrid_adaptation.py --reservoir-ckpt R.ckpt --rnn-ckpt G.ckpt --out runs/adapt
    python scripts/hybrid_adaptation.py --reservoir-ckpt R.ckpt --rnn-ckpt G.ckpt \
        --readout rls --protect --adam-lr 3e-5 --out runs/adapt_rls
"""

from __future__ import annotations

import argparse
import copy
import csv
from pathlib import Path

import torch

import torchrc
from torchrc.eval.adaptation import adaptation_run, cases, old_skills, plot_adaptation
from torchrc.hybrid import GradientAdapter, ReservoirAdapter


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reservoir-ckpt", required=True)
    ap.add_argument("--rnn-ckpt", default=None)
    ap.add_argument("--revs", type=int, default=20)
    ap.add_argument("--bpdc-lr", type=float, default=0.03)
    ap.add_argument("--adam-lr", type=float, default=1e-4)
    ap.add_argument("--rehearsal", action="store_true",
                    help="pseudo-rehearsal of the training pattern (both models)")
    ap.add_argument("--readout", choices=ReservoirAdapter.READOUTS, default="bpdc",
                    help="the reservoir's rule for the output rows")
    ap.add_argument("--protect", action="store_true",
                    help="reservoir: keep the training pattern with the training offsets (RLS "
                         "prior / OWM projection)")
    ap.add_argument("--owm-alpha", type=float, default=1e-3)
    ap.add_argument("--rls-delta", type=float, default=0.01)
    ap.add_argument("--prior-weight", type=float, default=1.0)
    ap.add_argument("--reset-every", type=int, default=None,
                    help="reset + settle the model (the predict protocol) every N samples while "
                         "adapting (e.g. 256: every revolution); default: one continuous run")
    ap.add_argument("--models", default="reservoir,rnn",
                    help="comma-separated subset of reservoir,rnn to run")
    ap.add_argument("--out", default="runs/adaptation")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    robot = torchrc.load_robot("asimo")
    ctrl = torchrc.WholeBodyController(robot)
    skills = old_skills()
    rehearsal = (torch.cat([x for x, _ in skills]),
                 torch.cat([o.expand(x.shape[0], 2, 3) for x, o in skills]))
    wanted = set(a.models.split(","))
    if not wanted <= {"reservoir", "rnn"}:
        ap.error(f"--models must name reservoir and/or rnn, got {a.models!r}")
    models = {"reservoir": a.reservoir_ckpt} if "reservoir" in wanted else {}
    if a.rnn_ckpt and "rnn" in wanted:
        models["rnn"] = a.rnn_ckpt
    if not models:
        ap.error("no model to run (--rnn-ckpt missing?)")
    protect = skills if a.protect else None
    reset = f" + reset/{a.reset_every}" if a.reset_every else ""
    label = a.readout + (" + protect" if a.protect else "") + (" + rehearsal" if a.rehearsal
                                                               else "") + reset
    from torch.utils.tensorboard import SummaryWriter

    rows, curves, lines = [], {}, []
    for case, (x, o) in cases().items():
        q_c, res_c = ctrl.track(x, o, return_residual=True)
        lines.append(f"- `{case}`: controller residual max {res_c[5:].max() * 1e3:.4f} mm "
                     "after the approach (reachable)")
        for name, path in models.items():
            m = copy.deepcopy(torchrc.load_model(path))
            reh = rehearsal if a.rehearsal else None
            learner = (ReservoirAdapter(m, bpdc_lr=a.bpdc_lr, rehearsal=reh, readout=a.readout,
                                        protect=protect, owm_alpha=a.owm_alpha,
                                        rls_delta=a.rls_delta, prior_weight=a.prior_weight,
                                        reset_every=a.reset_every)
                       if name == "reservoir" else GradientAdapter(m, lr=a.adam_lr, rehearsal=reh,
                                                                   reset_every=a.reset_every))
            w = SummaryWriter(str(out / "tb" / f"{name}-{case}"))
            r = adaptation_run(m, robot, case, learner, revs=a.revs, controller=ctrl, writer=w)
            w.close()
            curves[(name, case)] = r["per_rev"]
            rule = label if name == "reservoir" else "adam" + (" + rehearsal" if a.rehearsal
                                                                else "") + reset
            rows.append({"model": name, "rule": rule, "case": case, "rehearsal": a.rehearsal,
                         "ff_rev1_cm": 100 * r["per_rev"][0], "ff_last_cm": 100 * r["per_rev"][-1],
                         "first_rev_below_1cm": r["first_rev_below_1cm"],
                         "predict_before_cm": 100 * r["predict_before"],
                         "predict_after_cm": 100 * r["predict_after"],
                         "refined_max_mm": 1e3 * r["refined_max"],
                         "train_before_cm": " ".join(f"{100 * v:.2f}" for v in r["train_before"]),
                         "train_after_cm": " ".join(f"{100 * v:.2f}" for v in r["train_after"]),
                         "worst_train_change_pct": 100 * r["worst_change"],
                         "wall_s": r["wall_s"]})
            print(rows[-1], flush=True)
    with open(out / "adaptation.csv", "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    plot_adaptation(curves, out / "adaptation.png", title=f"reservoir: {label}")
    md = [f"| model | rule | case | ff rev 1 [cm] | ff rev {a.revs} [cm] | first rev < 1 cm | "
          "predict before → after [cm] | refined max [mm] | training offsets before → after [cm] "
          "| worst change | wall [s] |",
          "|---|---|---|---:|---:|---:|---|---:|---|---:|---:|"]
    for r in rows:
        md.append(f"| {r['model']} | {r['rule']} | {r['case']} | {r['ff_rev1_cm']:.2f} | {r['ff_last_cm']:.2f} | "
                  f"{r['first_rev_below_1cm'] or '–'} | {r['predict_before_cm']:.2f} → "
                  f"{r['predict_after_cm']:.2f} | {r['refined_max_mm']:.2f} | {r['train_before_cm']} → "
                  f"{r['train_after_cm']} | {r['worst_train_change_pct']:+.0f} % | {r['wall_s']:.0f} |")
    (out / "adaptation.md").write_text("\n".join(lines + [""] + md) + "\n")
    print("\n".join(lines + [""] + md))


if __name__ == "__main__":
    main()
