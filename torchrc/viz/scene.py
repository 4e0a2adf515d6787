"""One robot drawn in a viser scene: its URDF visuals and both tools, posed from torchrc's q.

The meshes come from the URDF through viser's URDF helper (``viser.extras.ViserUrdf`` on a
``yourdfpy.URDF``): the real robots' meshes (Talos, iCub, G1, from example-robot-data), the
ASIMO-like robot's boxes, cylinders and spheres. The tools are drawn as in the paper's figures: a
red segment from each wrist point ``F^w(q)`` to its tool tip ``e = F^w(q) + T^0_W(q)·d`` (eq. 1),
computed by torchrc's own kinematics; the URDF is posed by yourdfpy's forward kinematics from the
same joint values (active joints from q, locked joints at their locked values).
"""

from __future__ import annotations

from functools import partial

import numpy as np
import torch

from torchrc.errors import ExtraNotInstalledError

__all__ = ["RobotDrawing", "load_urdf", "require_viz", "urdf_config"]

TOOL_COLOR = (220, 30, 30)
GHOST_COLOR = (0.35, 0.6, 1.0, 0.35)


def require_viz():
    """Import and return viser; a ``ExtraNotInstalledError`` naming the extra when it is missing."""
    try:
        import viser
        import yourdfpy  # noqa: F401  (ViserUrdf needs it)
    except ImportError as exc:
        raise ExtraNotInstalledError(f"the viewer needs viser and yourdfpy ({exc.name} is missing): "
                                "pip install 'torchrc[viz]'") from None
    return viser


def load_urdf(robot):
    """The robot's URDF as a ``yourdfpy.URDF`` with its visual meshes loaded (``package://``
    and relative mesh paths are looked up from the URDF's folder upwards)."""
    require_viz()
    import yourdfpy

    return yourdfpy.URDF.load(robot.path, filename_handler=partial(
        yourdfpy.filename_handler_magic, dir=robot.path.parent))


def urdf_config(robot, joint_names, q, limits=None) -> np.ndarray:
    """The URDF's configuration for torchrc's joint angles: (..., n) -> (..., len(joint_names)).

    Each URDF joint takes q of the active joint of that name, else its locked value
    (``robot.adaptations["locked"]``), else 0 clipped into ``limits`` {name: (lower, upper)}.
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
    """A robot and its two tools in a viser scene, posed by :meth:`show`.

    Parameters
    ----------
    server : a ``viser.ViserServer``.
    robot : the ``ToolKinematics`` to draw.
    name : the scene node under which everything is drawn (``/robot``).
    urdf : a ``yourdfpy.URDF`` of the robot to reuse (default: :func:`load_urdf`).
    color : None for the URDF's own colours, or an RGBA tuple (floats 0..1) for every mesh, e.g.
        a transparent ghost ``GHOST_COLOR``.
    """

    def __init__(self, server, robot, name: str = "/robot", *, urdf=None, color=None) -> None:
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

    def config(self, q) -> np.ndarray:
        """The URDF configuration of q (n,) (:func:`urdf_config`)."""
        return urdf_config(self.robot, self.joint_names, q, self._limits)

    def show(self, q, offsets) -> np.ndarray:
        """Pose the robot at q (n,) and draw its tools for offsets (2, 3); -> tool tips (2, 3)."""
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
        return self._viser.show_visual

    @visible.setter
    def visible(self, on: bool) -> None:
        self._viser.show_visual = bool(on)
        self._tools.visible = bool(on)
        self._tips.visible = bool(on)
