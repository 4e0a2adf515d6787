"""Non-gradient online learning rules of the paper, as ``torch.optim.Optimizer`` subclasses.

* :class:`BPDC` -- backpropagation-decorrelation (Steil 2004) for the connections into the outputs.
* :class:`IntrinsicPlasticity` -- IP (Triesch 2005, Steil 2007) for the reservoir gain/bias.

Both read what :class:`torchrc.reservoir.Reservoir` recorded in its last step
(:attr:`~torchrc.reservoir.Reservoir.last_step`), never ``.grad``; their learning rates live in
``param_groups`` so any ``torch.optim.lr_scheduler`` (e.g. ``ExponentialLR``) drives them.
"""

from torchrc.optim.bpdc import BPDC
from torchrc.optim.ip import IntrinsicPlasticity

__all__ = ["BPDC", "IntrinsicPlasticity"]
