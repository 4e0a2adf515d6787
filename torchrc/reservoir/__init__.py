"""The reservoir network of the paper (eqs. 2-5, Table I) and its online training schedule.

    net = torchrc.Reservoir(12, 15, 500, seed=0)
    torchrc.reservoir.train_online(net, u, d, epochs=100)      # BPDC + IP, section IV.A

Files: ``connectivity`` (Table I, drawing a network), ``step`` (eqs. 2-4 as pure functions),
``state`` (dynamic state, the step trace), ``network`` (the nn.Module), ``signals`` (input checks
and shapes), ``fast`` (the compiled fast path and its plan cache), ``native`` + ``paper_kernel`` (the
native kernel, numba), ``sparse`` (CSR of the fixed rows), ``fused`` (training cycles in the kernel),
``online`` (the paper's schedule).
"""

from torchrc.reservoir.connectivity import CONNECTIONS, TABLE_I_INIT_RANGE, TABLE_I_SPARSENESS
from torchrc.reservoir.network import Reservoir
from torchrc.reservoir.online import (
    TrainingCurve,
    decay_gamma,
    make_learners,
    run_epoch,
    steps_per_epoch,
    train_online,
)
from torchrc.reservoir.state import ReservoirState, StepTrace

__all__ = ["CONNECTIONS", "TABLE_I_INIT_RANGE", "TABLE_I_SPARSENESS", "Reservoir",
           "ReservoirState", "StepTrace", "TrainingCurve", "decay_gamma", "make_learners",
           "run_epoch", "steps_per_epoch", "train_online"]
