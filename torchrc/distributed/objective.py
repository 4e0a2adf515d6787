"""One tuning trial, run wherever the executor puts it: for every seed and every split of the
space's objective (``Objective``), train the trial's config on
the split's training part and score its held-out chunks; the first (seed, split) reports its score
every epoch (pruning); the trial's value is the mean over all of them, weighted by the splits'
``weight`` (``extrapolate``: the cap splits one half, the tool folds the other), plus, with the
objective's ``free_run`` weight, that weight times the worst free run of a whole training segment
over all the trial's networks (``HoldoutData.free_run_score``: the stability term).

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

from torchrc.distributed import trial_stop
from torchrc.distributed.holdout import HoldoutData, Objective, Split
from torchrc.distributed.space import SearchSpace

__all__ = ["TrialJob", "run_trial", "build_trial", "evaluate_config", "trial_study"]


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

        score = self.data.score(pl_module)
        epoch = trainer.current_epoch
        self.last = (epoch, score)
        if math.isfinite(score):
            self.trial.report(score, epoch)
        if hasattr(self.storage, "record_heartbeat"):
            self.storage.record_heartbeat(self.trial_id)
        if not math.isfinite(score) or self.trial.should_prune():
            raise optuna.TrialPruned(f"pruned at epoch {epoch}: hold-out {score:.4g} m")


class _SafePoints(L.Callback):
    """``trial_stop.check`` after every training batch and epoch (a serial trial's stop)."""

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        trial_stop.check()

    def on_train_epoch_end(self, trainer, pl_module):
        trial_stop.check()


def build_trial(space: SearchSpace, values: dict, robot: str, seed: int,
                split: Split | None = None) -> tuple[L.LightningModule, HoldoutData, L.Trainer]:
    """The trial's model, data and trainer for one seed and split.

    Built through ``torchrc.training.build`` (the path of ``torchrc fit``) from the trial's config
    written to a temporary YAML.

    Parameters
    ----------
    space : SearchSpace
    values : dict
        The trial's sampled values (``trial.params``).
    robot : str
        Shipped robot name.
    seed : int
        The run's seed (``torchrc.training.seed_overrides``).
    split : Split, optional
        The training / held-out split (default: the ``holdout`` one).

    Returns
    -------
    tuple
        ``(model, HoldoutData, trainer)``, the trainer without callbacks, logger or checkpoints.
    """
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
    return cli.model, HoldoutData(cli.datamodule, split), cli.trainer


def _splits(space: SearchSpace, values: dict, robot: str) -> list[Split]:
    """The objective's splits of the trial's training set (its data module, read once)."""
    import importlib

    cfg = space.apply(values, robot)["data"]
    mod, _, cls = cfg["class_path"].rpartition(".")
    dm = getattr(importlib.import_module(mod), cls)(**(cfg.get("init_args") or {}))
    dm.setup("fit")
    data, n = dm.data, int(dm.data.segment_length)
    return space.objective.splits(list(data.names), n, data.offsets[::n], data.targets)


def evaluate_config(config: str | Path, robot: str, objective: str | Objective | None = None,
                    seeds: tuple[int, ...] = (0,), threads: int | str | None = None) -> dict:
    """Score one config with a tuning objective, outside any study (the value a trial of it
    would get).

    Parameters
    ----------
    config : str or Path
        Packaged config name or YAML path (its own robot is replaced by ``robot``).
    robot : str
        Shipped robot name.
    objective : str, Objective or None
        ``Objective.parse`` spec; default ``holdout``.
    seeds : tuple of int
        Networks trained per split; the value is the mean over seeds and splits.
    threads : int, str or None
        Intra-op threads (``torchrc.threads.intra_op_threads``; default 1).

    Returns
    -------
    dict
        As ``run_trial`` (``state``, ``value`` in m, ``scores`` per (seed, split) in that
        order, ``splits`` their names, ``seconds``).
    """
    from torchrc.threads import intra_op_threads

    space = SearchSpace(config=str(config), params={}, seeds=tuple(seeds),
                        objective=Objective.parse(objective))
    return run_trial(TrialJob(space, {}, str(robot), threads=intra_op_threads(threads)))


def trial_study(job: TrialJob, storage: object) -> object:
    """The study a trial reports to, with the pruner of the job's space.

    A study's pruner lives in the process, not in the storage: a worker that loaded the study
    without it would prune by Optuna's default median rule (from the first epoch, after 5 trials)
    instead of the space's ``pruner:`` settings.

    Parameters
    ----------
    job : TrialJob
        The trial (its ``study`` name and ``space``).
    storage : optuna.storages.BaseStorage
        The opened storage (``torchrc.distributed.storage.open_storage``).

    Returns
    -------
    optuna.Study
        The loaded study, its pruner ``MedianPruner(**job.space.pruner)``.
    """
    import optuna

    return optuna.load_study(study_name=job.study, storage=storage,
                             pruner=optuna.pruners.MedianPruner(**job.space.pruner))


def run_trial(job: TrialJob) -> dict:
    """Train ``job.values`` for every seed and split of the space's objective and score it.

    A training that diverges (non-finite values) is a failed trial, not an error. Trains with
    ``job.threads`` intra-op threads (restored afterwards).

    Parameters
    ----------
    job : TrialJob

    Returns
    -------
    dict
        ``state`` ("complete" | "pruned" | "fail"), ``value`` (the mean score in m, weighted by
        ``Split.weight``, plus ``free_run`` x the worst free run when the objective has one; or the
        pruned trial's last reported score, or None), ``scores`` (per (seed, split), seeds
        outer), ``splits`` (the split names), ``free_run`` (each (seed, split)'s
        ``free_run_score``, in the order of ``scores``; empty without the term), ``seconds``,
        ``message``.

    Raises
    ------
    Exception
        Whatever building or training raises, other than divergence and pruning.
    """
    from torchrc.threads import threads_scope

    with threads_scope(job.threads):
        return _run_trial(job)


def _run_trial(job: TrialJob) -> dict:
    from torchrc.distributed.rc_task import is_rc_config, score_rc

    cfg = job.space.apply(job.values, job.robot)
    if is_rc_config(cfg):   # an echo-state task: one ridge fit per seed, nothing to prune
        return score_rc(cfg, job.space.seeds)
    warnings.filterwarnings("ignore", module="lightning")
    logging.getLogger("lightning.pytorch").setLevel(logging.ERROR)
    logging.getLogger("lightning.fabric").setLevel(logging.ERROR)
    trial = storage = None
    if job.trial_id is not None:
        import optuna

        from torchrc.distributed.storage import open_storage

        storage = open_storage(job.storage)
        trial = optuna.trial.Trial(trial_study(job, storage), job.trial_id)
    t0 = time.perf_counter()
    splits = _splits(job.space, job.values, job.robot)
    names = [sp.name for sp in splits]
    scores: list[float] = []
    free: list[float] = []
    w_free = float(job.space.objective.free_run)

    def result(state: str, value, message: str = "", **extra) -> dict:
        return {"state": state, "value": value, "scores": scores, "splits": names,
                "free_run": free, "seconds": time.perf_counter() - t0, "message": message,
                **extra}

    first = True
    for seed in job.space.seeds:
        for split in splits:
            trial_stop.check()   # safe points for a trial in the driver's process
            model, data, trainer = build_trial(job.space, job.values, job.robot, seed, split)
            trainer.callbacks.append(_SafePoints())
            report = _Report(trial, job.trial_id, data, storage) if trial is not None and first \
                else None
            first = False
            if report is not None:
                trainer.callbacks.append(report)
            try:
                trainer.fit(model, datamodule=data)
            except FloatingPointError as exc:
                return result("fail", None, f"diverged: {exc}")
            except Exception as exc:
                if type(exc).__name__ == "TrialPruned":
                    epoch, score = report.last
                    return result("pruned", score, str(exc), step=epoch)
                raise
            trial_stop.check()
            scores.append(data.score(model))
            if not math.isfinite(scores[-1]):
                return result("fail", None, f"non-finite score on split {split.name}")
            if w_free:
                free.append(data.free_run_score(model))
                if not math.isfinite(free[-1]):
                    return result("fail", None, f"non-finite free run on split {split.name}")
    weights = [sp.weight for _ in job.space.seeds for sp in splits]
    value = sum(w * v for w, v in zip(weights, scores)) / sum(weights)
    return result("complete", value + (w_free * max(free) if free else 0.0))
