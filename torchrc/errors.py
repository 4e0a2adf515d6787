"""Every exception and warning torchrc raises, in one module (mink-style).

Each error derives from :class:`TorchrcError` *and* from the builtin it is (``ValueError``,
``KeyError``, ``RuntimeError``, ...), so ``except ValueError`` keeps working while
``except torchrc.errors.TorchrcError`` catches everything torchrc raises on purpose.

This module imports nothing from torchrc: every layer may use it.
"""

from __future__ import annotations

__all__ = ["CacheError", "ClampWarning", "KinematicsError", "KinematicsWarning", "MissingPackageError",
           "TorchrcError", "TorchrcWarning", "UnknownNameError", "URDFError"]


class TorchrcError(Exception):
    """Base of every error torchrc raises on purpose."""


class TorchrcWarning(UserWarning):
    """Base of every warning torchrc emits."""


class KinematicsError(TorchrcError, ValueError):
    """A robot description or a kinematics query is invalid."""


class URDFError(KinematicsError):
    """A URDF file cannot be used as a robot (malformed, unsupported or non-finite content)."""


class UnknownNameError(KinematicsError, KeyError):
    """A robot, link or joint name that does not exist (also a ``KeyError``)."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class MissingPackageError(KinematicsError):
    """The robot's URDF comes from a package that is not installed."""


class CacheError(TorchrcError, RuntimeError):
    """A cache folder cannot be trusted or used (the message says why and what to do)."""


class KinematicsWarning(TorchrcWarning):
    """A URDF was adapted to what torchrc can use (e.g. a continuous joint given limits)."""


class ClampWarning(TorchrcWarning):
    """A prediction left the robot's joint limits by more than
    ``torchrc.models.base.CLAMP_WARN_MARGIN`` and was clamped into them (warned once per model)."""
