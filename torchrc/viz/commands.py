"""The ``torchrc view`` and ``torchrc animate`` commands (argument parsing; ``torchrc.cli``
dispatches here).

Both take ``--robot`` (a shipped robot or a robot.yaml) and ``--ckpt`` (a checkpoint); without
``--robot`` the checkpoint's robot is used, and a checkpoint trained for another robot than
``--robot`` is one error line (``torchrc.load_model(..., robot=)``), as is an unknown robot.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from torchrc.viz.motions import ANIMATIONS

if TYPE_CHECKING:
    from torchrc.models.protocol import IKModel
    from torchrc.robot.kinematics import ToolKinematics

__all__ = ["ANIMATE_HELP", "VIEW_HELP", "animate_command", "robot_and_model", "view_command"]

VIEW_HELP = ("the robot in a 3-D browser viewer, the learned IK under the mouse: torchrc view "
             "[--robot R] [--ckpt PATH] [--port P]")
ANIMATE_HELP = ("the robot tracking a motion, learned vs controller: torchrc animate --ckpt PATH "
                "--motion circle|line|eight --out FILE.gif|.mp4")


def robot_and_model(robot: str | None, ckpt: str | None) -> tuple[ToolKinematics, IKModel | None]:
    """The robot and model of the command-line options (module docstring).

    Parameters
    ----------
    robot : str or None
        A shipped robot name or a robot.yaml (default: the checkpoint's robot, else asimo).
    ckpt : str or None
        A trained model's checkpoint.

    Returns
    -------
    tuple of (ToolKinematics, IKModel or None)
        The robot, and the model (``None`` without ``ckpt``).
    """
    import torchrc
    from torchrc.robot.description import shipped_robots
    from torchrc.viz.solvers import trained_robot

    if robot is not None and robot not in shipped_robots() and not Path(robot).exists():
        torchrc.load_robot(robot)          # an unknown robot: its error, before the checkpoint's
    model = None if ckpt is None else torchrc.load_model(ckpt, robot=robot)
    if robot is None:
        robot = trained_robot(model) if model is not None else "asimo"
    return torchrc.load_robot(robot), model


def view_command(argv: Sequence[str] | None) -> None:
    """``torchrc view``: the interactive viewer (``torchrc.viz.app.Viewer``).

    Parameters
    ----------
    argv : sequence of str or None
        The command's arguments (``None``: ``sys.argv[1:]``).
    """
    ap = argparse.ArgumentParser(prog="torchrc view", description=VIEW_HELP)
    ap.add_argument("--robot", default=None, help="shipped robot (asimo, talos, icub, g1) or a "
                    "robot.yaml (default: the checkpoint's robot, else asimo)")
    ap.add_argument("--ckpt", default=None, help="a trained model's checkpoint (default: none; "
                    "the viewer offers 'no model' and the controller)")
    ap.add_argument("--port", type=int, default=8080, help="port on 127.0.0.1 (default 8080; "
                    "the next free one if it is taken)")
    ap.add_argument("--steps", type=int, default=3, help="refinement steps (default 3)")
    ap.add_argument("--seconds", type=float, default=None, help="stop after this many seconds "
                    "(default: run until Ctrl-C)")
    args = ap.parse_args(argv)
    if not 0 < args.port < 65536:
        raise ValueError(f"--port must be in 1..65535, got {args.port}")
    from torchrc.viz.scene import require_viz

    require_viz()
    robot, model = robot_and_model(args.robot, args.ckpt)
    from torchrc.viz.app import Viewer

    with Viewer(robot, model, port=args.port, steps=args.steps) as v:
        if v.port_note:
            print(f"torchrc view: {v.port_note}")
        print(f"torchrc view: {robot.name} on {v.url} (Ctrl-C to stop)", flush=True)
        v.run(seconds=args.seconds)


def animate_command(argv: Sequence[str] | None) -> None:
    """``torchrc animate``: write a motion's animation (``torchrc.viz.animate.animate``).

    Parameters
    ----------
    argv : sequence of str or None
        The command's arguments (``None``: ``sys.argv[1:]``).
    """
    ap = argparse.ArgumentParser(prog="torchrc animate", description=ANIMATE_HELP)
    ap.add_argument("--ckpt", required=True, help="a trained model's checkpoint")
    ap.add_argument("--motion", required=True, choices=ANIMATIONS)
    ap.add_argument("--robot", default=None, help="shipped robot or a robot.yaml (default: the "
                    "checkpoint's robot)")
    ap.add_argument("--out", required=True, help="the file to write: .gif or .mp4")
    ap.add_argument("--frames", type=int, default=48, help="frames drawn (default 48)")
    ap.add_argument("--fps", type=float, default=12.0, help="frames per second (default 12)")
    ap.add_argument("--dpi", type=int, default=100, help="pixels per inch of the 9.6 x 4.8 in "
                    "frames (default 100: 960 x 480 pixels)")
    args = ap.parse_args(argv)
    from torchrc.viz.animate import animate, check_out

    check_out(args.out)
    robot, model = robot_and_model(args.robot, args.ckpt)
    path = animate(model, robot, args.motion, args.out, frames=args.frames, fps=args.fps,
                   dpi=args.dpi)
    print(f"wrote {path} ({args.frames} frames, {robot.name}, {args.motion})")
