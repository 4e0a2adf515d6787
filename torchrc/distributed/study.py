"""``torchrc tune`` (``tune``): an Optuna study over a config's search space, its trials as Ray tasks.

The driver asks the study for a trial (TPE sampler with ``constant_liar``, so parallel trials
spread out; median pruner on the per-epoch hold-out reports), hands it to the executor
(``torchrc.distributed.objective`` runs it on a worker), tells the study the outcome, and keeps
``workers`` trials in flight until the study holds ``trials`` finished (complete or pruned) trials
or ``timeout`` seconds have passed. ``trials`` counts the whole study, so rerunning the command
continues an interrupted study, and several ``torchrc tune`` processes (on several machines, with
one PostgreSQL storage) fill one study together.

The study records what it tunes (config, model class, robot, search-space digest); resuming it
for another model kind or robot is an error. The best configuration is written as a YAML that
``torchrc fit --config`` accepts, with the study's name and storage in its header.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import threading
import time
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import yaml

from torchrc.distributed import trial_stop
from torchrc.distributed.executor import RayExecutor, SerialExecutor
from torchrc.distributed.extra import require
from torchrc.distributed.holdout import Objective
from torchrc.distributed.objective import TrialJob, run_trial
from torchrc.distributed.rc_task import is_rc_config
from torchrc.distributed.space import SearchSpace, load_space
from torchrc.distributed.storage import HEARTBEAT_S, default_storage, open_storage, safe_url
from torchrc.errors import (
    RunInterrupted,
    SearchSpaceError,
    StorageError,
    StudyMismatchError,
    TaskError,
    TorchrcWarning,
)

__all__ = ["TuneResult", "tune", "start_config", "write_best_config", "MAX_CONSECUTIVE_ERRORS"]

#: trials in a row whose job raised (not a diverged training) before the search stops
MAX_CONSECUTIVE_ERRORS = 3


@dataclass
class TuneResult:
    """What ``tune`` did: the study, its best trial and config file, trial counts, wall time."""

    study: str
    storage: str
    best_value: float | None
    best_params: dict
    best_config: Path | None
    complete: int
    pruned: int
    failed: int
    ran: int
    wall_s: float
    objective: str = "holdout"
    base: str = ""


def _attrs(space: SearchSpace, robot: str) -> dict:
    cfg = space.base_config()
    rc = is_rc_config(cfg)
    return {"torchrc_config": Path(space.config).stem, "torchrc_robot": "-" if rc else str(robot),
            "torchrc_model": "torchrc.Reservoir" if rc else cfg["model"]["class_path"],
            "torchrc_space": space.digest(), "torchrc_objective": _objective_name(space),
            "torchrc_base": _base_name(space.config)}


def start_config(config: str, robot: str, preset: bool = True) -> str:
    """The config a study starts from.

    Parameters
    ----------
    config : str
        Config name or path.
    robot : str
        The study's robot.
    preset : bool
        Use the robot's preset where one ships (``torchrc.configs.presets.resolve``).

    Returns
    -------
    str
        The preset's path, or ``config``.
    """
    from torchrc.configs.presets import resolve

    return resolve(config, robot) if preset else str(config)


def _objective_name(space: SearchSpace) -> str:
    """What the study's values are: ``validation-nrmse`` (an echo-state task) or the IK
    objective (``holdout``, ``offset-out[:...]``)."""
    return "validation-nrmse" if is_rc_config(space.base_config()) else str(space.objective)


def _score_text(space: SearchSpace, value: float) -> str:
    """A trial's value in words, for the best config's header."""
    if is_rc_config(space.base_config()):
        return f"validation NRMSE {value:.6g} (the end of the training part)"
    return f"tool-tip error {value * 1000:.3f} mm on the {space.objective.describe()}"


def _base_name(config: str) -> str:
    """The config a study starts from, as recorded: a packaged name, ``presets/<robot>/<name>``
    or the path."""
    from torchrc.configs.presets import PRESET_DIR

    p = Path(str(config))
    if p.suffix and p.resolve().parent.parent == PRESET_DIR.resolve():
        return f"presets/{p.parent.name}/{p.stem}"
    return str(config)


def _check_study(study, space: SearchSpace, robot: str) -> None:
    """Record what the study tunes, or refuse a study that tunes something else."""
    want, have = _attrs(space, robot), study.user_attrs
    if "torchrc_model" not in have:
        for k, v in want.items():
            study.set_user_attr(k, v)
        return
    for key in ("torchrc_model", "torchrc_config", "torchrc_robot"):
        if have.get(key) != want[key]:
            raise StudyMismatchError(
                f"study '{study.study_name}' tunes {have.get('torchrc_config')} "
                f"({have.get('torchrc_model')}) on {have.get('torchrc_robot')}, not "
                f"{want['torchrc_config']} ({want['torchrc_model']}) on {want['torchrc_robot']}; "
                "choose another --study (its trials are kept)")
    # a study from before objectives were selectable used the hold-out
    if have.get("torchrc_objective", "holdout") != want["torchrc_objective"]:
        raise StudyMismatchError(
            f"study '{study.study_name}' scores trials by the {have.get('torchrc_objective', 'holdout')} "
            f"objective, not {want['torchrc_objective']} (their values do not compare); choose "
            "another --study (its trials are kept)")
    if have.get("torchrc_base", want["torchrc_base"]) != want["torchrc_base"]:
        warnings.warn(f"study '{study.study_name}' was started from {have['torchrc_base']}, now "
                      f"{want['torchrc_base']} (the values it does not vary differ); continuing "
                      "it", TorchrcWarning, stacklevel=3)
    if have.get("torchrc_space") != want["torchrc_space"]:
        warnings.warn(f"study '{study.study_name}' was started with another search space "
                      f"(digest {have.get('torchrc_space')}, now {want['torchrc_space']}); "
                      "continuing it", TorchrcWarning, stacklevel=3)


def write_best_config(path: Path, space: SearchSpace, robot: str, study: Any,
                      storage_url: str) -> Path:
    """Write the best trial's config as a YAML for ``torchrc fit --config`` (or a task config),
    atomically; the header names the study, its storage, the best score and the varied values.

    Parameters
    ----------
    path : Path
        Where to write.
    space : SearchSpace
    robot : str
        The study's robot.
    study : optuna.Study
        With at least one complete trial.
    storage_url : str
        The study's storage (its password is masked in the header).

    Returns
    -------
    Path
        ``path``.
    """
    from torchrc.paper.outputs import atomic_write_text

    best = study.best_trial
    cfg = space.apply(best.params, robot)
    n = sum(t.state.name in ("COMPLETE", "PRUNED") for t in study.get_trials(deepcopy=False))
    head = [f"# Tuned by `torchrc tune`: study '{study.study_name}' in {safe_url(storage_url)}",
            f"# (optuna-dashboard {safe_url(storage_url)}). Best of {n} finished trials: "
            f"#{best.number}, {_score_text(space, best.value)} (seeds {list(space.seeds)}),",
            f"# search space {Path(space.source).name} (digest {space.digest()})"
            + ("." if is_rc_config(cfg) else f", robot {robot}."),
            "# Varied: " + ", ".join(f"{k}={v!r}" for k, v in space.decode(best.params).items())]
    return atomic_write_text(path, "\n".join(head) + "\n" + yaml.safe_dump(cfg, sort_keys=False))


def _counts(study) -> dict[str, int]:
    out = {"COMPLETE": 0, "PRUNED": 0, "FAIL": 0, "RUNNING": 0, "WAITING": 0}
    for t in study.get_trials(deepcopy=False):
        out[t.state.name] = out.get(t.state.name, 0) + 1
    return out


def tune(config: str = "reservoir", robot: str = "asimo", trials: int = 20,
         timeout: float | None = None, storage: str | None = None, study: str | None = None,
         workers: int | None = None, address: str | None = None, space: str | Path | None = None,
         out: str | Path = "runs/tune", progress: bool = True,
         executor: SerialExecutor | RayExecutor | None = None,
         sampler_seed: int | None = None, enqueue_default: bool = False,
         threads: int | str | None = None,
         objective: str | Objective | None = None, preset: bool = True) -> TuneResult:
    """Run (or continue) the study until it holds ``trials`` finished trials or ``timeout`` s pass.

    Parameters
    ----------
    config : str
        Packaged config name, echo-state task or YAML path; its search space is
        ``configs/search/<name>.yaml`` unless ``space`` names another file.
    robot : str
        Shipped robot name (set for the model and the data; ignored by echo-state tasks).
    trials : int
        Finished (complete + pruned) trials the study should hold.
    timeout : float, optional
        Seconds after which no new trial starts (running ones finish).
    storage : str, optional
        SQLAlchemy URL (default ``sqlite:///<out>/optuna.db``).
    study : str, optional
        Study name (default ``<config>-<robot>``; an echo-state task: ``<config>``).
    workers : int, optional
        Local Ray on this many cores (default all).
    address : str, optional
        The Ray cluster to join.
    space : str or Path, optional
        The search space's YAML.
    out : str or Path
        Folder of the default storage and of the best config ``<out>/<study>.yaml``.
    progress : bool
        Show a progress bar.
    executor : SerialExecutor or RayExecutor, optional
        Run the trials here instead of a Ray started for this call.
    sampler_seed : int, optional
        Seed of the TPE sampler (default: the space's ``sampler.seed``).
    enqueue_default : bool
        A new study's first trial is the config's own values (``study.enqueue_trial``; the trial
        has user attribute ``torchrc_default``).
    threads : int or str, optional
        Intra-op torch threads of each trial (``torchrc.threads.intra_op_threads``; default 1).
    objective : str or Objective, optional
        The validation scheme (``parse``:
        ``"holdout"``, ``"offset-out"``, ``"offset-out:x-off,z-off"``); default the space's
        ``objective:`` (else holdout). A study keeps one objective.
    preset : bool
        A packaged ``config`` name starts from the robot's preset
        (``torchrc.configs.presets.resolve``) where one ships; False: the packaged config.

    Returns
    -------
    TuneResult

    Raises
    ------
    SearchSpaceError
        A malformed space or objective.
    StudyMismatchError
        The study tunes another config, model, robot or objective (its trials are kept).
    StorageError
        The storage cannot be opened.
    TaskError
        Trials failed ``MAX_CONSECUTIVE_ERRORS`` times in a row, or none completed.
    RunInterrupted
        SIGINT / SIGTERM (running trials marked failed, finished ones kept).
    """
    optuna = require("optuna", "torchrc tune")
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise ValueError(f"--trials must be a positive integer, got {trials!r}")
    if timeout is not None and not timeout > 0:
        raise ValueError(f"--timeout must be > 0 seconds, got {timeout!r}")
    t_start = time.perf_counter()
    config = start_config(config, robot, preset)
    sp = load_space(config, space)
    if objective is not None:
        sp = replace(sp, objective=Objective.parse(objective, "--objective"))
    from torchrc.robot.description import shipped_robots

    if str(robot) not in shipped_robots() and not str(robot).endswith((".yaml", ".yml")):
        raise KeyError(f"unknown robot '{robot}'; shipped robots are {sorted(shipped_robots())} "
                       "(or a robot.yaml)")
    out = Path(out)
    url = storage or default_storage(out)
    st = open_storage(url)
    rc = is_rc_config(sp.base_config())
    if rc and sp.objective != Objective():
        raise SearchSpaceError(f"{sp.source}: an echo-state task is scored by its validation "
                               f"NRMSE; the objective '{sp.objective}' is for the IK models")
    name = study or (Path(str(config)).stem if rc else f"{Path(str(config)).stem}-{robot}")
    opts = {"n_startup_trials": 10, **sp.sampler}
    if sampler_seed is not None:
        opts["seed"] = sampler_seed
    sampler = optuna.samplers.TPESampler(constant_liar=True, **opts)
    pruner = optuna.pruners.MedianPruner(**sp.pruner)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    # the driver beats for its trials itself (ask/tell, not Study.optimize)
    warnings.filterwarnings("ignore", message="Heartbeat of storage is supposed to be used")
    try:
        s = optuna.create_study(study_name=name, storage=st, sampler=sampler, pruner=pruner,
                                direction="minimize", load_if_exists=True)
    except Exception as exc:
        raise StorageError(f"cannot open study '{name}' in {safe_url(url)}: "
                           f"{str(exc).splitlines()[0] if str(exc) else exc!r}") from None
    if s.direction != optuna.study.StudyDirection.MINIMIZE:
        raise StudyMismatchError(f"study '{name}' maximizes; torchrc tune minimizes the hold-out "
                                 "error: choose another --study")
    _check_study(s, sp, robot)
    with warnings.catch_warnings():   # trials of a process that stopped beating -> failed
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(s)
    if opts.get("seed") is not None and "torchrc_sampler_seed" not in s.user_attrs:
        s.set_user_attr("torchrc_sampler_seed", int(opts["seed"]))   # rebuilds the same study
    if enqueue_default and not s.get_trials(deepcopy=False):
        s.enqueue_trial(sp.default_values(), user_attrs={"torchrc_default": True})
    study_id = st.get_study_id_from_name(name)
    from torchrc.threads import intra_op_threads

    n_threads = intra_op_threads(threads)
    own = executor is None
    ex = executor if executor is not None else RayExecutor(workers=workers, address=address)
    from tqdm.auto import tqdm

    counts = _counts(s)
    bar = tqdm(total=trials, initial=min(trials, counts["COMPLETE"] + counts["PRUNED"]),
               desc=f"study {name}", unit="trial", disable=not progress, dynamic_ncols=True)
    inflight: dict = {}
    asked = None   # a trial being submitted (a serial executor runs it inside submit)
    ran, errors, last_error = 0, 0, ""
    driver = f"{socket.gethostname()}:{os.getpid()}"   # which tune process ran a trial
    # a signal sets a flag, checked between steps (so the study's bookkeeping is never cut); a
    # trial running in this process checks it too, at its own safe points (``trial_stop``)
    stop = _StopFlag()
    beat = time.monotonic()
    try:
        with stop:
            while True:
                stop.check()
                counts = _counts(s)
                finished = counts["COMPLETE"] + counts["PRUNED"]
                bar.n = min(trials, finished)
                bar.refresh()
                in_time = timeout is None or time.perf_counter() - t_start < timeout
                while (in_time and len(inflight) < ex.workers
                       and finished + counts["RUNNING"] < trials):
                    stop.check()
                    asked = s.ask(sp.distributions())
                    asked.set_user_attr("driver", driver)
                    tid = st.get_trial_id_from_study_id_trial_number(study_id, asked.number)
                    job = TrialJob(sp, dict(asked.params), str(robot), name, url, tid, n_threads)
                    handle = ex.submit(run_trial, job)   # serial: runs the trial now
                    inflight[handle] = asked
                    asked = None
                    counts["RUNNING"] += 1
                if not inflight:
                    break
                # short waits: a signal is acted on within a second (the handler only sets a flag)
                done, _ = ex.wait(list(inflight), timeout=1.0)
                stop.check()
                for h in done:
                    trial = inflight.pop(h)
                    ran += 1
                    try:
                        res = ex.result(h)
                    except TaskError as exc:
                        errors, last_error = errors + 1, str(exc)
                        _finish(s, trial, optuna.trial.TrialState.FAIL, error=str(exc))
                        if errors >= MAX_CONSECUTIVE_ERRORS:
                            raise TaskError(f"{errors} trials in a row failed; the last: "
                                            f"{last_error}") from exc
                        continue
                    errors = 0
                    trial.set_user_attr("seconds", round(res["seconds"], 3))
                    if res["state"] == "complete":
                        trial.set_user_attr("scores", res["scores"])
                        _finish(s, trial, None, value=res["value"])
                    elif res["state"] == "pruned":
                        _finish(s, trial, optuna.trial.TrialState.PRUNED)
                    else:
                        _finish(s, trial, optuna.trial.TrialState.FAIL, error=res["message"])
                if time.monotonic() - beat > HEARTBEAT_S / 2:   # the workers beat too; this
                    beat = time.monotonic()                      # covers a busy worker
                    for trial in inflight.values():
                        st.record_heartbeat(st.get_trial_id_from_study_id_trial_number(
                            study_id, trial.number))
                if done and any(t.state.name == "COMPLETE" for t in s.get_trials(deepcopy=False)):
                    bar.set_postfix(best=f"{s.best_value:.4g}" if rc else
                                    f"{s.best_value * 1000:.3f} mm")
    except BaseException:
        # a signal or a failure: stop our in-flight trials (their Ray tasks are cancelled) and
        # mark them failed "interrupted"; every finished trial stays in the study
        if asked is not None:
            inflight[None] = asked
        for h, trial in inflight.items():
            if h is not None:
                ex.cancel(h)
            _finish(s, trial, optuna.trial.TrialState.FAIL, error="interrupted")
        inflight.clear()
        if stop.signum is not None:   # whatever the signal surfaced as (Lightning: SystemExit)
            raise RunInterrupted(stop.signum) from None
        raise
    finally:
        bar.close()
        best_path = None
        counts = _counts(s)
        if counts["COMPLETE"]:
            safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", name)
            best_path = write_best_config(out / f"{safe}.yaml", sp, str(robot), s, url)
        if own:
            ex.close()
    if not counts["COMPLETE"] and last_error:
        raise TaskError(f"no trial completed; the last error: {last_error}")
    return TuneResult(study=name, storage=safe_url(url),
                      best_value=s.best_value if counts["COMPLETE"] else None,
                      best_params=sp.decode(s.best_params) if counts["COMPLETE"] else {},
                      best_config=best_path, complete=counts["COMPLETE"],
                      pruned=counts["PRUNED"], failed=counts["FAIL"], ran=ran,
                      wall_s=time.perf_counter() - t_start, objective=_objective_name(sp),
                      base=_base_name(sp.config))


class _StopFlag:
    """SIGINT / SIGTERM while the study runs -> ``signum`` set; the driver loop checks it
    (``check``) between one-second waits, so the signal never surfaces inside Ray's code,
    which could swallow a ``KeyboardInterrupt``, nor inside the study's bookkeeping. The request
    also reaches a trial running in this process (``torchrc.distributed.trial_stop``), which
    stops at its next safe point. Installed only in the main thread; the previous handlers come
    back on exit."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signum: int | None = None
        self._old: dict = {}

    def _handler(self, signum, frame) -> None:
        if self.signum is None:
            self.signum = signum
            trial_stop.request(signum)

    def check(self) -> None:
        """Raise ``RunInterrupted`` once a signal has come."""
        if self.signum is not None:
            raise RunInterrupted(self.signum)

    def __enter__(self):
        trial_stop.clear()
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc) -> bool:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        self._old.clear()
        trial_stop.clear()
        return False


def _finish(study, trial, state, value: float | None = None, error: str = "") -> None:
    """``study.tell`` that tolerates a trial another process already closed (stale heartbeat)."""
    if error:
        try:
            trial.set_user_attr("error", error[:500])
        except Exception:
            pass
    try:
        if state is None:
            study.tell(trial, value)
        else:
            study.tell(trial, state=state)
    except (RuntimeError, ValueError) as exc:
        warnings.warn(f"trial #{trial.number} was already finished elsewhere: {exc}",
                      TorchrcWarning, stacklevel=2)
