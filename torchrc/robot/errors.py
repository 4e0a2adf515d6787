"""Exceptions and warnings of the robot layer (mink-style: one small module, clear names).

Every error is a ``ValueError`` (or, for a name that does not exist, also a ``KeyError``), so
callers that catch the built-in types keep working.
"""

from __future__ import annotations

__all__ = ["KinematicsError", "KinematicsWarning", "UnknownNameError", "URDFError"]


class KinematicsError(ValueError):
    """A robot description or a kinematics query is invalid."""


class URDFError(KinematicsError):
    """A URDF file cannot be used as a robot (malformed, unsupported or non-finite content)."""


class UnknownNameError(KinematicsError, KeyError):
    """A robot, link or joint name that does not exist (also a ``KeyError``)."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class KinematicsWarning(UserWarning):
    """A URDF was adapted to what torchrc can use (e.g. a continuous joint given limits)."""
