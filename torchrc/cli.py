"""The ``torchrc`` command line: ``torchrc <command> [options]``.

Commands are looked up lazily so ``torchrc --help`` is fast. Every command turns the library's
``ValueError``/``KeyError``/``FileNotFoundError``/``OSError`` into one clear error line (exit 2), no
traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

COMMANDS = {
    "demo": "load the robot and draw a few postures (a quick look at the kinematics)",
}


def _demo(argv):
    ap = argparse.ArgumentParser(prog="torchrc demo", description=COMMANDS["demo"])
    ap.add_argument("--robot", default="asimo", help="shipped robot name or URDF path")
    ap.add_argument("--out", default="runs/demo", help="output folder (default: runs/demo)")
    args = ap.parse_args(argv)
    import torch

    import torchrc
    from torchrc.plots import draw_postures

    robot = torchrc.load_robot(args.robot)
    q = torch.zeros(3, robot.dof, dtype=robot.dtype)
    names = robot.joint_names

    def setq(i, **kw):
        for k, v in kw.items():
            q[i, names.index(k)] = v

    arm = dict(l_shoulder_pitch=-0.5, l_shoulder_roll=0.2, l_elbow=-1.4,
               r_shoulder_pitch=-0.5, r_shoulder_roll=-0.2, r_elbow=-1.4)
    setq(1, **arm)
    setq(2, **{**arm, "hip_z": -0.1, "hip_pitch": 0.3, "r_shoulder_pitch": -1.2, "r_elbow": -0.6,
               "r_wrist": 1.0})
    q = robot.clamp(q)
    offsets = torch.tensor([[0.05, 0.0, 0.0], [0.15, 0.0, 0.05]], dtype=robot.dtype)
    out = Path(args.out)
    path = out / "robot.png"
    draw_postures(robot, q, offsets, title=f"{robot.name}: three postures, tool offsets in red",
                  path=path)
    tips = robot.tool_tips(q, offsets)
    print(f"{robot.name}: {robot.dof} joints {names}")
    for i in range(q.shape[0]):
        print(f"posture {i}: tool tips left {tips[i, 0].tolist()} right {tips[i, 1].tolist()}")
    print(f"wrote {path}")


def _usage() -> str:
    lines = ["usage: torchrc <command> [options]", "", "commands:"]
    lines += [f"  {name:<10} {text}" for name, text in COMMANDS.items()]
    lines += ["", "Run 'torchrc <command> --help' for a command's options."]
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    cmd, rest = argv[0], argv[1:]
    handlers = {"demo": _demo}
    if cmd not in handlers:
        print(f"torchrc: unknown command '{cmd}'\n\n{_usage()}", file=sys.stderr)
        return 2
    try:
        handlers[cmd](rest)
    except (ValueError, KeyError, FileNotFoundError, OSError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"torchrc {cmd}: error: {msg}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
