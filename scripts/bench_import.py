"""Import cost of torchrc against ``import torch`` alone, as ratios measured in the same run.

Each case runs in a fresh interpreter (nothing cached in ``sys.modules``; the OS file cache is
warmed by one discarded round), the cases interleaved round by round, and the median of the
rounds is reported. The time is the import statement's wall time, measured inside the child.

    python scripts/bench_import.py [--rounds 7]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys

CASES = {
    "import torch": "import torch",
    "import torchrc": "import torchrc",
    "import torchrc.robot": "import torchrc.robot",
    "import torchrc.reservoir": "import torchrc.reservoir",
    "import torchrc.optim": "import torchrc.optim",
    "import torchrc.hybrid": "import torchrc.hybrid",
    "torchrc.Reservoir + torchrc.HybridIK": "import torchrc; torchrc.Reservoir; torchrc.HybridIK",
    "torchrc.load_robot('asimo')": "import torchrc; torchrc.load_robot('asimo')",
    "import torchrc.models (training stack)": "import torchrc.models",
}


def time_once(code: str) -> float:
    probe = ("import time\nt0 = time.perf_counter()\n" + code.replace("; ", "\n")
             + "\nprint(time.perf_counter() - t0)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return float(out.stdout.split()[-1])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args(argv)
    for code in CASES.values():  # warm the file cache
        time_once(code)
    times: dict[str, list[float]] = {name: [] for name in CASES}
    for _ in range(args.rounds):
        for name, code in CASES.items():
            times[name].append(time_once(code))
    anchor = statistics.median(times["import torch"])
    print(f"python {sys.version.split()[0]}, median of {args.rounds} fresh interpreters per case")
    print(f"{'case':<40} {'median s':>9} {'x torch':>8}")
    for name, ts in times.items():
        t = statistics.median(ts)
        print(f"{name:<40} {t:9.3f} {t / anchor:8.2f}")


if __name__ == "__main__":
    main()
