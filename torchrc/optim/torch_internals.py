"""The import path of torch's internals used by :mod:`torchrc.optim` and :mod:`torchrc.reservoir`.

The functions live in :mod:`torchrc.compat.torch` (the one module that reads torch's private
state); they are re-exported here for the modules that import them from this path.
"""

from torchrc.compat.torch import (
                                  fast_forward_scheduler,
                                  has_step_hooks,
                                  run_own_step_hooks,
                                  tensor_version,
)

__all__ = ["fast_forward_scheduler", "has_step_hooks", "run_own_step_hooks", "tensor_version"]
