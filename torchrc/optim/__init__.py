"""Non-gradient online learning rules of the paper, as ``torch.optim.Optimizer`` subclasses.

* ``BPDC`` -- backpropagation-decorrelation (Steil 2004) for the connections into the outputs.
* ``IntrinsicPlasticity`` -- IP (Triesch 2005, Steil 2007) for the reservoir gain/bias.
* ``ReadoutRLS`` -- recursive least squares on the output rows, optionally with an
  old-skill prior (online adaptation without forgetting; not an ``Optimizer``, no lr).
* ``OutputProjection`` -- projects output-row updates away from old inputs (OWM).

Both read what ``torchrc.reservoir.Reservoir`` recorded in its last step
(``last_step``), never ``.grad``; their learning rates live in
``param_groups`` so any ``torch.optim.lr_scheduler`` (e.g. ``ExponentialLR`` with
``decay_gamma``) drives them. The update math is in the pure functions ``bpdc_update_``
and ``ip_update_``.
"""

from torchrc.optim.bpdc import BPDC, bpdc_update_
from torchrc.optim.ip import IntrinsicPlasticity, ip_update_
from torchrc.optim.owm import OutputProjection, owm_projectors
from torchrc.optim.rls import ReadoutRLS, rls_update_
from torchrc.optim.rows import OutputRows
from torchrc.optim.schedule import decay_factor, decay_gamma

__all__ = ["BPDC", "IntrinsicPlasticity", "OutputProjection", "OutputRows", "ReadoutRLS",
           "bpdc_update_", "decay_factor", "decay_gamma", "ip_update_", "owm_projectors",
           "rls_update_"]
