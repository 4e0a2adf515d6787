"""One robot drawn in a viser scene: its URDF visuals and both tools, posed from torchrc's q.

The meshes come from the URDF through viser's URDF helper (``viser.extras.ViserUrdf`` on a
``yourdfpy.URDF``): the real robots' meshes (Talos, iCub, G1, from example-robot-data), the
ASIMO-like robot's boxes, cylinders and spheres. The tools are drawn as in the paper's figures: a
red segment from each wrist point ``F^w(q)`` to its tool tip ``e = F^w(q) + T^0_W(q)·d`` (eq. 1),
computed by torchrc's own kinematics; the URDF is posed by yourdfpy's forward kinematics from the
same joint values (active joints from q, locked joints at their locked values).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from torchrc.errors import ExtraNotInstalledError
from torchrc.types import TensorLike

if TYPE_CHECKING:
    from torchrc.robot.kinematics import ToolKinematics

__all__ = ["RobotDrawing", "load_urdf", "require_viz", "urdf_config"]

TOOL_COLOR = (220, 30, 30)
GHOST_COLOR = (0.35, 0.6, 1.0, 0.35)


def require_viz() -> ModuleType:
    """Import and return viser.

    Returns
    -------
    ModuleType
        ``viser``.

    Raises
    ------
    ExtraNotInstalledError
        viser or yourdfpy is missing (the message names the ``viz`` extra).
    """
    try:
        import viser
        import yourdfpy  # noqa: F401  (ViserUrdf needs it)
    except ImportError as exc:
        raise ExtraNotInstalledError(f"the viewer needs viser and yourdfpy ({exc.name} is missing): "
                                "pip install 'torchrc[viz]'") from None
    return viser


def load_urdf(robot: ToolKinematics) -> Any:
    """The robot's URDF with its visual meshes loaded.

    ``package://`` and relative mesh paths are looked up from the URDF's folder upwards.

    Parameters
    ----------
    robot : ToolKinematics
        The robot (its ``path``).

    Returns
    -------
    yourdfpy.URDF
        The URDF.
    """
    require_viz()
    import yourdfpy

    return yourdfpy.URDF.load(robot.path, filename_handler=partial(
        yourdfpy.filename_handler_magic, dir=robot.path.parent))


def urdf_config(robot: ToolKinematics, joint_names: Sequence[str], q: TensorLike,
                limits: dict | None = None) -> np.ndarray:
    """The URDF's configuration for torchrc's joint angles.

    Each URDF joint takes q of the active joint of that name, else its locked value
    (``robot.adaptations["locked"]``), else 0 clipped into ``limits``.

    Parameters
    ----------
    robot : ToolKinematics
        The robot.
    joint_names : sequence of str
        The URDF's actuated joints, in its order.
    q : TensorLike, shape (..., n)
        torchrc's joint angles (``robot.joint_names`` order).
    limits : dict, optional
        URDF joint name -> (lower, upper).

    Returns
    -------
    ndarray, shape (..., len(joint_names))
        The configuration.

    Raises
    ------
    ValueError
        ``q`` does not have ``robot.dof`` columns.
    """
    q = np.asarray(torch.as_tensor(q).detach().cpu(), dtype=float)
    if q.shape[-1] != robot.dof:
        raise ValueError(f"q must have shape (..., {robot.dof}), got {q.shape}")
    locked = robot.adaptations.get("locked", {})
    out = np.zeros((*q.shape[:-1], len(joint_names)))
    for k, name in enumerate(joint_names):
        if name in robot.joint_names:
            out[..., k] = q[..., robot.joint_names.index(name)]
        elif name in locked:
            out[..., k] = locked[name]
        elif limits is not None and name in limits:
            lo, hi = limits[name]
            out[..., k] = min(max(0.0, lo if lo is not None else 0.0),
                              hi if hi is not None else 0.0)
    return out


class RobotDrawing:
    """A robot and its two tools in a viser scene, posed by ``show``.

    Parameters
    ----------
    server : viser.ViserServer
        The server.
    robot : ToolKinematics
        The robot to draw.
    name : str, default "/robot"
        The scene node under which everything is drawn.
    urdf : yourdfpy.URDF, optional
        The robot's URDF to reuse (default: ``load_urdf``).
    color : tuple of float, optional
        None for the URDF's own colours, or an RGBA tuple (floats 0..1) for every mesh, e.g.
        a transparent ghost ``GHOST_COLOR``.
    """

    def __init__(self, server: Any, robot: ToolKinematics, name: str = "/robot", *,
                 urdf: Any = None, color: tuple[float, ...] | None = None) -> None:
        require_viz()
        from viser.extras import ViserUrdf

        self.robot, self.name = robot, name
        self.urdf = urdf if urdf is not None else load_urdf(robot)
        self._viser = ViserUrdf(server, self.urdf, root_node_name=name, mesh_color_override=color)
        self.joint_names = tuple(self._viser.get_actuated_joint_names())
        self._limits = self._viser.get_actuated_joint_limits()
        self._tools = server.scene.add_line_segments(
            f"{name}/tools", points=np.zeros((2, 2, 3)), colors=TOOL_COLOR, thickness=0.008)
        self._tips = server.scene.add_point_cloud(
            f"{name}/tips", points=np.zeros((2, 3)), colors=TOOL_COLOR, point_size=0.025,
            point_shape="circle")
        self.q = None

    def config(self, q: TensorLike) -> np.ndarray:
        """The URDF configuration of a posture (``urdf_config``).

        Parameters
        ----------
        q : TensorLike, shape (n,)
            Joint angles.

        Returns
        -------
        ndarray
            The configuration of the URDF's actuated joints.
        """
        return urdf_config(self.robot, self.joint_names, q, self._limits)

    def show(self, q: TensorLike, offsets: TensorLike) -> np.ndarray:
        """Pose the robot and draw its tools.

        Parameters
        ----------
        q : TensorLike, shape (n,)
            Joint angles.
        offsets : TensorLike, shape (2, 3)
            Tool offsets (m).

        Returns
        -------
        ndarray, shape (2, 3)
            The tool tips (m).
        """
        rb = self.robot
        q = torch.as_tensor(q, dtype=rb.dtype, device=rb.device)
        d = torch.as_tensor(offsets, dtype=rb.dtype, device=rb.device)
        self._viser.update_cfg(self.config(q))
        with torch.no_grad():
            wrists = rb.wrists(q).cpu().numpy()
            tips = rb.tool_tips(q, d).cpu().numpy()
        self._tools.points = np.stack([wrists, tips], axis=1).astype(np.float32)
        self._tips.points = tips.astype(np.float32)
        self.q = q
        return tips

    @property
    def visible(self) -> bool:
        """Whether the robot and its tools are drawn (settable)."""
        return self._viser.show_visual

    @visible.setter
    def visible(self, on: bool) -> None:
        self._viser.show_visual = bool(on)
        self._tools.visible = bool(on)
        self._tips.visible = bool(on)
