"""The achievable floor of the sweeps: the smallest eq. (6) error that ANY joint angles within the
limits reach on each sweep point, measured the way the sweeps measure a model.

    python scripts/sweep_floor.py [--robots asimo talos icub g1] [--all]
                                  [--rows runs/presets2/eval] [--out docs/sweep_floor]

A learned model can do no better than this on a point; where the floor of a point is above a
target, no model meets that target. ``FloorIK`` is a model of the protocol (``predict(targets,
offsets) -> q``), so its rows come from ``torchrc.eval.sweeps.evaluate`` on the same cases, the
same offsets and the same clamped error as every model's. Per sample it returns the best of:

1. the analytic controller's posture (``torchrc.data.ground_truth``, ``settle="solve"``, as
   ``torchrc.eval.sweeps.reference`` — what the models are trained on), and, for every sample that
   posture leaves farther than ``tol`` from its targets,
2. L-BFGS-B on the sample's eq. (6) error ``‖F_l(q) − e_l‖ + ‖F_r(q) − e_r‖`` within the joint
   limits (a box), started from that posture, the default posture and ``HybridIK``'s restart
   postures.

Also measured: how far the floor's postures (the controller's: the ground truth the models are
trained on) lie outside the joint ranges of the robot's training data — per sample the largest
excess over the joints, in units of that joint's standard deviation in the training data — the
joint-space extrapolation a model has to make on that point.

By default the points of the preset targets: spatial r = 20 cm (2×), tool 15 cm (3×) and the
Table II tests; ``--all`` every spatial radius and tool length. Errors in the rows are metres;
the tables give cm, spatial and tool also divided by the robot's scale (as the targets are).
``--rows DIR`` adds models: the ``DIR/ROBOT-*.json`` sweep rows (``scripts/tune_presets.py`` caches
them) of the reservoir and MLP configs that ship for the robot now, next to the floor (model −
floor); ``--every-model`` all of them. Writes ``OUT.json`` and ``OUT.md``.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
import warnings
from pathlib import Path

import numpy as np
import torch

#: ASIMO's default reservoir (docs/results): spatial 2x and tool 3x errors (cm) — the targets
ASIMO_SPATIAL_20, ASIMO_TOOL_15 = 2.67, 2.57


class FloorIK:
    """Per sample, the best posture within the limits that the controller and a box-constrained
    optimiser find (module docstring).

    Parameters
    ----------
    robot : ToolKinematics
        The robot.
    tol : float, default 1e-5
        Samples the controller leaves within ``tol`` metres of both targets are not optimised.
    restarts : int, default 4
        How many of ``HybridIK``'s restart postures also start the optimiser.
    max_iter : int, default 500
        L-BFGS-B iterations per start.
    """

    def __init__(self, robot, tol: float = 1e-5, restarts: int = 4, max_iter: int = 500) -> None:
        from torchrc.hybrid import HybridIK

        self.robot, self.tol, self.max_iter = robot, float(tol), int(max_iter)
        hyb = HybridIK(None, robot, restarts=max(restarts, 1))
        self.default = hyb.controller.default_posture.to(torch.float64)
        self.starts = hyb.restart_postures.to(torch.float64)[:restarts]
        self.lower = robot.lower.to(torch.float64).cpu().numpy()
        self.upper = robot.upper.to(torch.float64).cpu().numpy()
        #: of the last predict call: samples optimised, the controller's and the floor's error
        self.last_stats: dict = {}
        #: the last predict call's postures (T, n)
        self.last_q: torch.Tensor | None = None

    def errors(self, q: torch.Tensor, x: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
        """The per-sample eq. (6) error (mean of both hands, q clamped), (T,)."""
        from torchrc.robot.metrics import tool_tip_distances

        return tool_tip_distances(self.robot, q, x, d, clamp=True).mean(-1)

    def optimise(self, q0: torch.Tensor, x: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
        """L-BFGS-B on the summed per-sample error within the limits (samples are independent,
        so the sum's minimiser is every sample's); q0 (T, n) -> q (T, n).

        Each distance is smoothed as ``sqrt(r² + s²)`` (a hand that reaches its target makes
        eq. (6) kinked), with ``s`` = 1 mm, 10 µm, 0.1 µm, 1 nm in turn, each stage started
        from the last (continuation).
        """
        import scipy.optimize as so

        T, n = q0.shape
        bounds = list(zip(np.tile(self.lower, T), np.tile(self.upper, T)))
        v = np.clip(q0.numpy(), self.lower, self.upper).reshape(-1)
        for s in (1e-3, 1e-5, 1e-7, 1e-9):
            def f(v, s2=s * s):
                q = torch.from_numpy(v.reshape(T, n))
                e, J = self.robot.tool_tips_and_jacobian(q, d)
                r = e.to(torch.float64) - x
                nr = torch.sqrt((r ** 2).sum(-1) + s2)                   # (T, 2)
                g = torch.einsum("tk,tkn->tn", (r / nr[..., None]).reshape(T, 6),
                                 J.to(torch.float64))
                return float(nr.sum()), g.reshape(-1).numpy()

            v = so.minimize(f, v, jac=True, method="L-BFGS-B", bounds=bounds,
                            options={"maxiter": self.max_iter, "ftol": 1e-15, "gtol": 1e-11,
                                     "maxcor": 30}).x
        return torch.from_numpy(v.reshape(T, n))

    def predict(self, targets: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
        """The floor postures of a trajectory.

        Parameters
        ----------
        targets : Tensor, shape (T, 2, 3)
            Tool-tip targets (m).
        offsets : Tensor, shape (2, 3) or (T, 2, 3)
            Tool offsets (m).

        Returns
        -------
        Tensor, shape (T, n)
            Joint angles within the limits.
        """
        from torchrc.data import ground_truth

        x = torch.as_tensor(targets, dtype=torch.float64)
        d = torch.as_tensor(offsets, dtype=torch.float64).expand(x.shape[0], 2, 3)
        q = ground_truth(x, d, self.robot, settle="solve", cache=True).to(torch.float64)
        err = self.errors(q, x, d)
        todo = (err > self.tol).nonzero().flatten()
        ctrl = float(err.mean())
        if todo.numel():
            xs, ds = x[todo], d[todo]
            best_q, best = q[todo].clone(), err[todo].clone()
            for q0 in [q[todo], *(s.expand(todo.numel(), -1) for s in
                                  (self.default, *self.starts))]:
                qs = self.optimise(q0.clone(), xs, ds)
                es = self.errors(qs, xs, ds)
                better = es < best
                best_q[better], best[better] = qs[better], es[better]
            q[todo], err[todo] = best_q, best
        self.last_stats = {"optimised": int(todo.numel()), "controller": ctrl,
                           "floor": float(err.mean())}
        self.last_q = q
        return q


def target_cases(ws, full: bool = False) -> list:
    """The cases of the preset targets (spatial 20 cm, tool 15 cm, Table II), or with ``full``
    every spatial radius and tool length as well."""
    from torchrc.eval.sweeps import (
        SPATIAL_RADII,
        TOOL_LENGTHS,
        spatial_cases,
        test_cases,
        tool_cases,
    )

    radii, lengths = (SPATIAL_RADII, TOOL_LENGTHS) if full else ((0.20,), (0.15,))
    return spatial_cases(radii, ws=ws) + tool_cases(lengths, ws=ws) + test_cases(ws=ws)


def floor_rows(robot_name: str, full: bool = False, progress: bool = True) -> tuple[list, dict]:
    """The floor's sweep rows (model ``"floor"``) and the controller's, for one robot."""
    from tqdm import tqdm

    import torchrc
    from torchrc.data import placement, training_set
    from torchrc.eval.sweeps import evaluate

    robot = torchrc.load_robot(robot_name)
    ws = placement(robot)
    cases = target_cases(ws, full)
    floor = FloorIK(robot)
    train_q = training_set(robot).d.to(torch.float64)           # (T, n): what the models learn
    q_lo, q_hi, q_sd = train_q.amin(0), train_q.amax(0), train_q.std(0).clamp_min(1e-9)
    rows, ctrl, optimised = [], [], 0
    bar = tqdm(total=len(cases), desc=f"floor {robot_name}", disable=not progress)
    for case in cases:
        row = evaluate(floor, robot, [case], "floor")[0]
        rows.append(row)
        ctrl.append({**row, "model": "controller", "error": floor.last_stats["controller"]})
        # how far outside the training data's joint ranges the floor's postures lie: per
        # sample the largest excess over the joints, in units of that joint's training std
        excess = torch.maximum(floor.last_q - q_hi, q_lo - floor.last_q).clamp_min(0.0)
        rows.append({**row, "model": "excess-std", "error": float((excess / q_sd).amax(-1).mean())})
        rows.append({**row, "model": "excess-rad", "error": float(excess.amax(-1).mean())})
        optimised += floor.last_stats["optimised"]
        bar.update(1)
    bar.close()
    return rows + ctrl, {"scale": ws.scale, "dof": robot.dof, "optimised_samples": optimised,
                         "samples": sum(c.targets.shape[0] for c in cases)}


SUMMARIES = (("spatial 20 / scale", "SPATIAL_20", True), ("tool 15 / scale", "TOOL_15", True),
             ("circle", "TEST_CIRCLE", False), ("line", "TEST_LINE", False),
             ("static", "TEST_STATIC", False))


def summarise(rows: list, model: str, scale: float) -> list[float]:
    """[spatial 20 / scale, tool 15 / scale, circle, line, static] in cm (mean over seeds)."""
    from torchrc.eval import summaries

    return [getattr(summaries, key).stat(rows, model)[0] * 100 / (scale if scaled else 1.0)
            for _, key, scaled in SUMMARIES]


def _values(config: str | Path, robot: str) -> dict:
    """A config's values with the robot keys dropped (a packaged name or a YAML path)."""
    import yaml

    from torchrc.training import CONFIG_DIR

    path = Path(config)
    if not path.suffix:
        path = CONFIG_DIR / f"{config}.yaml"
    cfg = yaml.safe_load(path.read_text())
    for part in ("model", "data"):
        (cfg.get(part, {}).get("init_args") or {}).pop("robot", None)
    return cfg


def model_rows(folder: Path | None, robot: str, every: bool = False) -> dict[str, list]:
    """Sweep rows of models trained on ``robot`` from ``folder/ROBOT-*.json`` (``"config"`` and
    ``"rows"`` keys, as ``scripts/tune_presets.py`` caches them): those whose config has the
    values of what ships for the robot now (``torchrc.configs.presets.resolve``), labelled
    ``"CONFIG (ships)"``; with ``every`` all of them, labelled by file name."""
    from torchrc.configs.presets import resolve

    out: dict[str, list] = {}
    if folder is None:
        return out
    shipped = {c: _values(resolve(c, robot), robot) for c in ("reservoir", "mlp")}
    for path in sorted(folder.glob(f"{robot}-*.json")):
        rec = json.loads(path.read_text())
        cfg = str(rec.get("config"))
        if rec.get("robot") != robot or "rows" not in rec or (Path(cfg).suffix
                                                             and not Path(cfg).is_file()):
            continue
        rows = [r for r in rec["rows"] if r["model"] == "m"]
        if every:
            out[path.stem[len(robot) + 1:]] = rows
            continue
        values = _values(rec["config"], robot)
        for config, ship in shipped.items():
            if values == ship and f"{config} (ships)" not in out:
                out[f"{config} (ships)"] = rows
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["asimo", "talos", "icub", "g1"])
    ap.add_argument("--all", action="store_true", help="every spatial radius and tool length")
    ap.add_argument("--rows", type=Path, default=None,
                    help="a folder of model rows ROBOT-LABEL.json (scripts/tune_presets.py eval/)")
    ap.add_argument("--every-model", action="store_true",
                    help="every row file of --rows, not only the configs that ship now")
    ap.add_argument("--out", default="docs/sweep_floor", help="writes OUT.json and OUT.md")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore")
    logging.getLogger("torchrc").setLevel(logging.ERROR)
    from torchrc.eval import summaries
    from torchrc.threads import threads_scope

    cols = [name for name, _, _ in SUMMARIES]
    lines = ["| robot | scale | what | " + " | ".join(f"{c} (cm)" for c in cols) + " |",
             "|---|---|---|" + "---|" * len(cols)]
    record: dict = {"targets_cm": {"spatial_20_scaled": ASIMO_SPATIAL_20,
                                   "tool_15_scaled": ASIMO_TOOL_15}, "robots": {}}
    t_all = time.perf_counter()
    for robot in args.robots:
        t0 = time.perf_counter()
        with threads_scope(1):
            rows, info = floor_rows(robot, args.all, progress=not args.no_progress)
        info["seconds"] = round(time.perf_counter() - t0, 1)
        scale = info["scale"]
        entry = {**info, "summary_cm": {}, "rows": [r for r in rows if r["model"] == "floor"]}
        floor = summarise(rows, "floor", scale)
        for label, model in (("floor", "floor"), ("controller", "controller")):
            vals = summarise(rows, model, scale)
            entry["summary_cm"][label] = dict(zip(cols, vals))
            lines.append(f"| {robot} | {scale:.3f} | {label} | "       # µm: the floor is small
                         + " | ".join(f"{v * 1e4:.2f} µm" for v in vals) + " |")
        ex = {unit: [getattr(summaries, key).stat(rows, f"excess-{unit}")[0]
                     for _, key, _ in SUMMARIES] for unit in ("std", "rad")}
        entry["joint_excess"] = {unit: dict(zip(cols, v)) for unit, v in ex.items()}
        lines.append(f"| {robot} | {scale:.3f} | joint excess beyond the training data | "
                     + " | ".join(f"{a:.2f} σ / {b:.3f} rad" for a, b in zip(ex["std"], ex["rad"]))
                     + " |")
        for label, mrows in model_rows(args.rows, robot, args.every_model).items():
            vals = summarise(mrows, "m", scale)
            entry["summary_cm"][label] = dict(zip(cols, vals))
            lines.append(f"| {robot} | {scale:.3f} | {label} (− floor) | "
                         + " | ".join(f"{v:.2f} ({v - f:.2f})" for v, f in zip(vals, floor))
                         + " |")
        record["robots"][robot] = entry
        print("\n".join(lines[-(len(entry['summary_cm']) + 1):]), flush=True)
        print(f"{robot}: {info['optimised_samples']} of {info['samples']} samples optimised "
              f"beyond the controller, {info['seconds']:.0f} s", flush=True)
    record["seconds"] = round(time.perf_counter() - t_all, 1)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(record, indent=1) + "\n")
    head = [f"Generated by `python scripts/sweep_floor.py --robots {' '.join(args.robots)}"
            f"{' --all' if args.all else ''}{f' --rows {args.rows}' if args.rows else ''}"
            f"{' --every-model' if args.every_model else ''}`"
            f" ({record['seconds']:.0f} s). Targets (cm): spatial 20 / scale ≤ "
            f"{ASIMO_SPATIAL_20}, tool 15 / scale ≤ {ASIMO_TOOL_15}.", ""]
    out.with_suffix(".md").write_text("\n".join(head + lines) + "\n")
    print("\n".join(lines))
    print(f"wrote {out.with_suffix('.json')} and {out.with_suffix('.md')}")


if __name__ == "__main__":
    main()
