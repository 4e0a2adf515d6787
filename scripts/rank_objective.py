"""Does a tuning objective rank configs the way the target sweeps do?

For configs whose sweep rows are already measured (``scripts/tune_presets.py``'s ``<out>/eval/``
files: rows of every sweep, seeds 0 and 1), score each config with an objective
(``torchrc.distributed.objective.evaluate_config``: training data only, never the sweeps) and
compare its ranking with the sweeps' spatial 2x and tool 3x errors (divided by the robot's scale):

    python scripts/rank_objective.py --objective extrapolate --seeds 0 1 \\
        --entry talos default reservoir runs/presets2/eval/talos-reservoir-default.json ...

Per entry the objective's per-split scores are cached in ``--out`` (a rerun only computes what is
missing). Reported, for the objective's tool folds (= the ``offset-out`` objective), its cap
splits (spatial), its free-run stability term where it has one (``;free_run=W``: the worst free
run of a whole training segment over the entry's networks) and its value: the pairs of configs of one robot that it orders as the sweep does
(concordant pairs, in all and per robot), and Spearman's rank correlation of value / the robot's first entry's value
against the same ratio of the sweep, pooled over robots.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
import warnings
from itertools import combinations
from pathlib import Path


def sweep_errors(rows_file: Path, robot: str) -> dict[str, float]:
    """Spatial 2x and tool 3x errors / scale (cm), mean over the file's seeds."""
    import torchrc
    from torchrc.data import placement
    from torchrc.eval.summaries import SPATIAL_20, TOOL_15

    rows = json.loads(rows_file.read_text())["rows"]
    scale = placement(torchrc.load_robot(robot)).scale
    sp, tl = (x.stat(rows, "m")[0] * 100 / scale for x in (SPATIAL_20, TOOL_15))
    return {"spatial": sp, "tool": tl, "both": (sp + tl) / 2}


def objective_parts(entry: dict, objective: str, seeds: list[int], cache: Path) -> dict:
    """The objective's scores of one config (cached): per split name the mean over seeds (m)."""
    from torchrc.distributed.objective import evaluate_config

    key = f"{entry['robot']}-{entry['label']}-{objective.replace(';', '_').replace(':', '_')}" \
          f"-s{'_'.join(map(str, seeds))}.json"
    path = cache / key
    if path.is_file():
        return json.loads(path.read_text())
    res = evaluate_config(entry["config"], entry["robot"], objective, seeds=tuple(seeds),
                          threads=1)
    per: dict[str, list[float]] = {}
    k = len(res["splits"])
    for i, score in enumerate(res["scores"]):
        per.setdefault(res["splits"][i % k], []).append(score)
    free = res.get("free_run") or []
    out = {"value": res["value"], "splits": {n: sum(v) / len(v) for n, v in per.items()},
           "scores": res["scores"], "free_run": free, "free": max(free) if free else float("nan"),
           "seconds": res["seconds"], **entry}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out))
    return out


def concordance(entries: list[dict], obj_key: str, sweep_key: str) -> dict[str, tuple[int, int]]:
    """Per robot (agreeing pairs, pairs) over the pairs of configs of that robot."""
    per: dict[str, tuple[int, int]] = {}
    for a, b in combinations(entries, 2):
        if a["robot"] != b["robot"]:
            continue
        agree, total = per.get(a["robot"], (0, 0))
        ok = (a[obj_key] - b[obj_key]) * (a[sweep_key] - b[sweep_key]) > 0
        per[a["robot"]] = (agree + ok, total + 1)
    return per


def main(argv: list[str] | None = None) -> None:
    """Command line (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objective", default="extrapolate")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--entry", nargs=4, action="append", required=True,
                    metavar=("ROBOT", "LABEL", "CONFIG", "ROWS"))
    ap.add_argument("--out", default="runs/rank")
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore")
    logging.getLogger("lightning.pytorch").setLevel(logging.ERROR)
    from scipy.stats import spearmanr

    t0 = time.perf_counter()
    entries = []
    for robot, label, config, rows in args.entry:
        e = {"robot": robot, "label": label, "config": config, "rows": rows}
        parts = objective_parts(e, args.objective, args.seeds, Path(args.out))
        caps = [v for n, v in parts["splits"].items() if n.startswith("cap-")]
        tools = [v for n, v in parts["splits"].items() if not n.startswith("cap-")]
        e.update(sweep_errors(Path(rows), robot), value=parts["value"],
                 tools=sum(tools) / len(tools), caps=sum(caps) / len(caps) if caps else float("nan"),
                 free=parts.get("free", float("nan")), seconds=parts["seconds"],
                 split_scores=parts["splits"])
        entries.append(e)
        print(f"{robot} {label}: value {e['value'] * 1e3:.3f} mm, tool folds "
              f"{e['tools'] * 1e3:.3f}, caps {e['caps'] * 1e3:.3f} ("
              + ", ".join(f"{n} {v * 1e3:.2f}" for n, v in parts["splits"].items())
              + f"), worst free run {e['free'] * 1e3:.2f}; sweeps spatial {e['spatial']:.2f} tool {e['tool']:.2f} cm "
              f"({parts['seconds']:.0f} s)", flush=True)
    first = {}
    for e in entries:
        first.setdefault(e["robot"], e)
    lines = ["| objective part | sweep | concordant pairs (same robot) | Spearman of ratios to the "
             "robot's first entry |", "|---|---|---|---|"]
    has_free = all(e["free"] == e["free"] for e in entries)
    for okey in ("tools", "caps") + (("free",) if has_free else ()) + ("value",):
        for skey in ("spatial", "tool", "both"):
            per = concordance(entries, okey, skey)
            a, n = (sum(v[i] for v in per.values()) for i in (0, 1))
            robots = ", ".join(f"{r} {x}/{y}" for r, (x, y) in per.items())
            xs = [e[okey] / first[e["robot"]][okey] for e in entries if e is not first[e["robot"]]]
            ys = [e[skey] / first[e["robot"]][skey] for e in entries if e is not first[e["robot"]]]
            rho = spearmanr(xs, ys).statistic if len(xs) > 2 else float("nan")
            lines.append(f"| {okey} | {skey} | {a}/{n} ({robots}) | {rho:.2f} (n={len(xs)}) |")
    print("\n".join(lines))
    print(f"objective {args.objective}, seeds {args.seeds}; {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
