"""The optional ``distributed`` extra (Ray, Optuna): imported only by the function that needs it."""

from __future__ import annotations

import importlib
from types import ModuleType

from torchrc.errors import ExtraNotInstalledError

__all__ = ["EXTRA", "require"]

#: the pyproject extra that installs Ray, Optuna and the PostgreSQL driver
EXTRA = "distributed"


def require(module: str, feature: str) -> ModuleType:
    """Import ``module`` (``"ray"``, ``"optuna"``) or raise one line naming the extra to install.

    Parameters
    ----------
    module : str
        The module to import.
    feature : str
        What needs it (named in the error).

    Returns
    -------
    ModuleType
        The module.

    Raises
    ------
    ExtraNotInstalledError
        ``module`` is not installed: ``pip install 'torchrc[distributed]'``.
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ExtraNotInstalledError(
            f"{feature} needs the package '{module.split('.')[0]}', which is not installed: "
            f"pip install 'torchrc[{EXTRA}]' (without it, everything else runs serially)") from exc
