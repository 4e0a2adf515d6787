"""Trained inverse-kinematics models: the protocol, the one base class, checkpoints and kinds.

    model = torchrc.load_model("runs/paper/checkpoints/reservoir-seed0.ckpt")   # any kind
    q_hat = model.predict(targets (T, 2, 3), offsets (T, 2, 3) or (2, 3))      # (T, 15)
"""

from torchrc.models.base import IKModule, check_batch, decay_factor
from torchrc.models.checkpoint import (
    CLASS_KEY,
    DIGEST_KEY,
    KIND_KEY,
    CheckpointedModel,
    check_device,
    count_optimizer_step,
    load_model,
    verify_checkpoint,
    weights_digest,
)
from torchrc.models.protocol import IKModel, run_recurrent
from torchrc.models.registry import kind_of, model_class, register_kind
from torchrc.models.reservoir_ik import ReservoirIK

__all__ = ["CLASS_KEY", "DIGEST_KEY", "KIND_KEY", "check_device", "weights_digest", "CheckpointedModel", "IKModel", "IKModule", "ReservoirIK",
           "check_batch", "count_optimizer_step", "decay_factor", "kind_of", "load_model",
           "model_class", "register_kind", "run_recurrent", "verify_checkpoint"]
