"""The robot layer's exceptions and warnings; defined in ``torchrc.errors``, re-exported here.

Every error is a ``ValueError`` (or, for a name that does not exist, also a ``KeyError``), so
callers that catch the built-in types keep working.
"""

from __future__ import annotations

from torchrc.errors import KinematicsError, KinematicsWarning, UnknownNameError, URDFError

__all__ = ["KinematicsError", "KinematicsWarning", "UnknownNameError", "URDFError"]
