"""Every exception and warning torchrc raises, in one module (mink-style).

Each error derives from ``TorchrcError`` *and* from the builtin it is (``ValueError``,
``KeyError``, ``RuntimeError``, ...), so ``except ValueError`` keeps working while
``except torchrc.errors.TorchrcError`` catches everything torchrc raises on purpose.

This module imports nothing from torchrc: every layer may use it.
"""

from __future__ import annotations

__all__ = ["CacheError", "CheckpointError", "ClampWarning", "ClusterError", "DataError",
           "ExtraNotInstalledError", "KinematicsError", "KinematicsWarning", "MissingPackageError",
           "OutputBusyError", "OutputPathError", "ReadoutError", "ReservoirConfigError",
           "SearchSpaceError", "StorageError", "StudyMismatchError", "TaskError", "TorchrcError",
           "TorchrcWarning", "UnknownNameError", "URDFError"]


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


class OutputPathError(TorchrcError, OSError):
    """An output path that would leave its output folder or go through a symbolic link."""


class OutputBusyError(TorchrcError, OSError):
    """Another torchrc run holds the output folder's lock."""


class CheckpointError(TorchrcError, ValueError):
    """A checkpoint file that torchrc refuses to load (unreadable, modified, not torchrc's)."""


class KinematicsWarning(TorchrcWarning):
    """A URDF was adapted to what torchrc can use (e.g. a continuous joint given limits)."""


# ---------------------------------------------------------------- distributed (tune, Ray)
class ExtraNotInstalledError(TorchrcError, ImportError):
    """An optional feature was asked for whose extra (``pip install 'torchrc[NAME]'``) is missing."""


class SearchSpaceError(TorchrcError, ValueError):
    """A hyper-parameter search space (YAML) is invalid: an unknown key, a bad range or type."""


class StudyMismatchError(TorchrcError, ValueError):
    """An existing Optuna study tunes another model kind or robot than the one asked for."""


class StorageError(TorchrcError, ConnectionError):
    """A study storage (SQLite file, SQLAlchemy URL) cannot be opened."""


class ClusterError(TorchrcError, ConnectionError):
    """A Ray cluster address does not answer, or the cluster cannot be started."""


class TaskError(TorchrcError, RuntimeError):
    """A job run by an executor raised, or its worker died more often than it may be retried."""


class ReservoirConfigError(TorchrcError, ValueError):
    """A reservoir knob out of range (spectral radius 0 or inf, leak outside (0, 1], ...)."""


class ReadoutError(TorchrcError, ValueError):
    """A readout cannot be fitted (wrong shapes, washout >= length, a singular ridge problem)."""


class DataError(TorchrcError, ValueError):
    """A series or dataset request is invalid (NaN/inf values, bad lengths or parameters)."""


class ClampWarning(TorchrcWarning):
    """A prediction left the robot's joint limits by more than
    ``torchrc.models.base.CLAMP_WARN_MARGIN`` and was clamped into them (warned once per model)."""


class RunInterrupted(KeyboardInterrupt):
    """A run stopped by a signal (SIGINT / SIGTERM) after cleaning up; ``signum`` says which.

    A ``KeyboardInterrupt``, not an error: nothing failed, and ``except Exception`` passes it on.
    """

    def __init__(self, signum: int):
        import signal

        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)
