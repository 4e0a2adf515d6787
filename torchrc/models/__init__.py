"""Trained inverse-kinematics models: the protocol, checkpoints, and the reservoir IK module.

    model = torchrc.load_model("runs/paper/checkpoints/reservoir-seed0.ckpt")   # any kind
    q_hat = model.predict(targets (T, 2, 3), offsets (T, 2, 3) or (2, 3))      # (T, 15)
"""

from torchrc.models.checkpoint import CLASS_KEY, CheckpointedModel, count_optimizer_step, load_model
from torchrc.models.protocol import IKModel, run_recurrent
from torchrc.models.reservoir_ik import ReservoirIK

__all__ = ["CLASS_KEY", "CheckpointedModel", "IKModel", "ReservoirIK", "count_optimizer_step",
           "load_model", "run_recurrent"]
