"""The reservoir network of the paper (eqs. 2-5, Table I) and its online training schedule.

    net = torchrc.Reservoir(12, 15, 500, seed=0)
    torchrc.reservoir.train_online(net, u, d, epochs=100)      # BPDC + IP, section IV.A
"""

from torchrc.reservoir.network import (
    CONNECTIONS,
    TABLE_I_INIT_RANGE,
    TABLE_I_SPARSENESS,
    Reservoir,
    StepTrace,
)
from torchrc.reservoir.online import (
    TrainingCurve,
    decay_gamma,
    make_learners,
    run_epoch,
    steps_per_epoch,
    train_online,
)

__all__ = ["CONNECTIONS", "TABLE_I_INIT_RANGE", "TABLE_I_SPARSENESS", "Reservoir", "StepTrace",
           "TrainingCurve", "decay_gamma", "make_learners", "run_epoch", "steps_per_epoch",
           "train_online"]
