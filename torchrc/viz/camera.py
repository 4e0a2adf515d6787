"""A pinhole camera for the viewer: look-at orientation and the projection of world points.

viser's cameras follow the OpenCV convention: camera x to the right, y down, z forward (the
viewing direction). For a camera at ``p`` looking at ``t`` with world up ``u = (0, 0, 1)``::

    z_c = (t - p) / |t - p|,   x_c = z_c × u / |z_c × u|,   y_c = z_c × x_c
    R = [x_c y_c z_c]                                   (camera -> world, columns)

A world point ``X`` lands at pixel ``(W/2 + f X_c/Z_c, H/2 + f Y_c/Z_c)`` with
``X_c = Rᵀ (X - p)`` and ``f = (H/2) / tan(fov/2)`` (``fov`` vertical, radians).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Camera", "view_of"]


@dataclass(frozen=True)
class Camera:
    """A camera at ``position`` looking at ``target`` with vertical field of view ``fov``."""

    position: tuple
    target: tuple
    fov: float = 0.8

    @property
    def rotation(self) -> np.ndarray:
        """Camera -> world rotation (3, 3), columns x_c, y_c, z_c (module docstring)."""
        p, t = np.asarray(self.position, float), np.asarray(self.target, float)
        z = t - p
        z /= np.linalg.norm(z)
        x = np.cross(z, (0.0, 0.0, 1.0))
        if np.linalg.norm(x) < 1e-9:
            raise ValueError("the camera looks straight up or down; move it")
        x /= np.linalg.norm(x)
        return np.stack([x, np.cross(z, x), z], axis=1)

    @property
    def wxyz(self) -> np.ndarray:
        """The rotation as a unit quaternion (w, x, y, z), what viser takes."""
        import viser.transforms as tf

        return tf.SO3.from_matrix(self.rotation).wxyz

    def project(self, points: np.ndarray, height: int, width: int) -> np.ndarray:
        """Pixels (u right, v down) of world points.

        Parameters
        ----------
        points : array_like, shape (..., 3)
            World points (m).
        height, width : int
            The image size (pixels).

        Returns
        -------
        ndarray, shape (..., 2)
            ``(u, v)`` pixel coordinates.
        """
        X = (np.asarray(points, float) - np.asarray(self.position, float)) @ self.rotation
        f = (height / 2) / np.tan(self.fov / 2)
        return np.stack([width / 2 + f * X[..., 0] / X[..., 2],
                         height / 2 + f * X[..., 1] / X[..., 2]], axis=-1)


def view_of(points: np.ndarray, fov: float = 0.8, azimuth: float = 0.5, elevation: float = 0.25,
            margin: float = 1.3) -> Camera:
    """A camera that sees all ``points``.

    It stands in front of them (+x), turned by ``azimuth`` about z and raised by ``elevation``,
    far enough that their bounding sphere, times ``margin``, fills the vertical field of view.

    Parameters
    ----------
    points : array_like, shape (N, 3)
        World points (m).
    fov : float, default 0.8
        Vertical field of view (rad).
    azimuth : float, default 0.5
        The view direction's turn about z (rad).
    elevation : float, default 0.25
        Its height (rad).
    margin : float, default 1.3
        Factor on the bounding sphere's radius.

    Returns
    -------
    Camera
        The camera.
    """
    pts = np.asarray(points, float).reshape(-1, 3)
    lo, hi = pts.min(0), pts.max(0)
    center = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-3)
    dist = margin * radius / np.sin(fov / 2)
    d = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                  np.sin(elevation)])
    return Camera(tuple(center + dist * d), tuple(center), fov)
