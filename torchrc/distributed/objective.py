"""One tuning trial, run wherever the executor puts it: train the trial's config on the training
part of the data, report the hold-out score every epoch (pruning), return the final score.

The trial talks to the study's storage itself (``optuna.trial.Trial(study, trial_id)``): its
per-epoch reports and the pruning decision go through the shared storage, so a worker on another
machine prunes like one here (a SQLite file therefore only serves one machine; a cluster shares a
PostgreSQL URL).
"""

from __future__ import annotations

import logging
import math
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import lightning as L
import yaml

from torchrc.distributed.holdout import HoldoutData, holdout_score
from torchrc.distributed.space import SearchSpace

__all__ = ["TrialJob", "run_trial", "build_trial"]


@dataclass
class TrialJob:
    """What a worker needs for one trial (plain data: it travels to Ray workers)."""

    space: SearchSpace
    values: dict
    robot: str
    study: str = ""
    storage: str = ""
    trial_id: int | None = None
    threads: int = 1


class _Report(L.Callback):
    """After every epoch: hold-out score -> ``trial.report(score, epoch)``; prune if told to."""

    def __init__(self, trial, trial_id: int, data: HoldoutData, storage):
        self.trial, self.trial_id, self.data, self.storage = trial, trial_id, data, storage
        self.last: tuple[int, float] | None = None

    def on_train_epoch_end(self, trainer, pl_module):
        import optuna

        score = holdout_score(pl_module, self.data.u_all, self.data.segment_length)
        epoch = trainer.current_epoch
        self.last = (epoch, score)
        if math.isfinite(score):
            self.trial.report(score, epoch)
        if hasattr(self.storage, "record_heartbeat"):
            self.storage.record_heartbeat(self.trial_id)
        if not math.isfinite(score) or self.trial.should_prune():
            raise optuna.TrialPruned(f"pruned at epoch {epoch}: hold-out {score:.4g} m")


def build_trial(space: SearchSpace, values: dict, robot: str, seed: int):
    """The trial's (model, HoldoutData, trainer) for one seed, through ``torchrc.training.build``
    (the path of ``torchrc fit``) on the trial's config written to a temporary YAML."""
    from torchrc.training import build, seed_overrides

    cfg = space.apply(values, robot)
    with tempfile.TemporaryDirectory(prefix="torchrc-trial-") as tmp:
        path = Path(tmp) / "trial.yaml"
        path.write_text(yaml.safe_dump(cfg, sort_keys=False))
        cli = build(path, seed_overrides(path, seed) + [
            "--trainer.callbacks=[]", "--trainer.logger=false",
            "--trainer.enable_checkpointing=false", "--trainer.enable_progress_bar=false",
            "--trainer.enable_model_summary=false", "--trainer.accelerator=cpu",
            "--trainer.devices=1"])
    return cli.model, HoldoutData(cli.datamodule), cli.trainer


def run_trial(job: TrialJob) -> dict:
    """Train ``job.values`` for every seed of the space; returns {"state": "complete" | "pruned" |
    "fail", "value": mean hold-out score (m) or the pruned trial's last score, "scores",
    "seconds", "message"}.

    A training that diverges (non-finite values) is a failed trial, not an error. Trains with
    ``job.threads`` intra-op threads (restored afterwards).
    """
    from torchrc.threads import threads_scope

    with threads_scope(job.threads):
        return _run_trial(job)


def _run_trial(job: TrialJob) -> dict:
    warnings.filterwarnings("ignore", module="lightning")
    logging.getLogger("lightning.pytorch").setLevel(logging.ERROR)
    logging.getLogger("lightning.fabric").setLevel(logging.ERROR)
    trial = storage = None
    if job.trial_id is not None:
        import optuna

        from torchrc.distributed.storage import open_storage

        storage = open_storage(job.storage)
        study = optuna.load_study(study_name=job.study, storage=storage)
        trial = optuna.trial.Trial(study, job.trial_id)
    t0 = time.perf_counter()
    scores: list[float] = []
    for i, seed in enumerate(job.space.seeds):
        model, data, trainer = build_trial(job.space, job.values, job.robot, seed)
        report = _Report(trial, job.trial_id, data, storage) if trial is not None and i == 0 else None
        if report is not None:
            trainer.callbacks.append(report)
        try:
            trainer.fit(model, datamodule=data)
        except FloatingPointError as exc:
            return {"state": "fail", "value": None, "scores": scores,
                    "seconds": time.perf_counter() - t0, "message": f"diverged: {exc}"}
        except Exception as exc:
            if type(exc).__name__ == "TrialPruned":
                epoch, score = report.last
                return {"state": "pruned", "value": score, "step": epoch, "scores": scores,
                        "seconds": time.perf_counter() - t0, "message": str(exc)}
            raise
        scores.append(holdout_score(model, data.u_all, data.segment_length))
        if not math.isfinite(scores[-1]):
            return {"state": "fail", "value": None, "scores": scores,
                    "seconds": time.perf_counter() - t0, "message": "non-finite hold-out score"}
    return {"state": "complete", "value": sum(scores) / len(scores), "scores": scores,
            "seconds": time.perf_counter() - t0, "message": ""}
