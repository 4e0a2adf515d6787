"""``torchrc reproduce``: data, training, every sweep, figures, report — one command.

Steps (each with a progress bar): generate or load the training set and the controller's ground
truth on every sweep case (cached on disk); for every model and seed, build it from its packaged
config (``torchrc.training.build``, the same path as ``torchrc fit``), train it under
``lightning.Trainer`` with a TensorBoard logger (``<out>/tb/<model>/seed<k>``), save
``<out>/checkpoints/<model>-seed<k>.ckpt``, run every sweep and log the errors as scalars; then
write ``rows.csv``, the figures (``<out>/figures/*.png``) and, last, ``report.md``. A run that fails
leaves no ``report.md``, so an incomplete folder never looks complete.

Continuing: every saved checkpoint is recorded in ``<out>/resume.json`` with what it was trained
from (config, overrides, seed, robot). Rerunning into a folder that a stopped run left (a torchrc
output without ``report.md``) reuses each checkpoint whose record matches instead of training it
again (its sweeps are rerun; its TensorBoard training curves are not kept). A finished folder is
rerun from scratch.

Threads: the run uses ``torchrc.threads.threads_scope`` (1 intra-op thread unless ``threads``
or ``TORCHRC_THREADS`` says otherwise); the training of each (model, seed) is independent, so
parallelism belongs across them.

TensorBoard scalar tags (identical for every model, so ``tensorboard --logdir <out>/tb`` overlays
them): ``sweep/spatial/<offset>`` (step = radius in mm), ``sweep/tool/<direction>`` (step = length in
mm), ``sweep/<test-circle|test-line|test-static>/<offset>`` (step 0), ``summary/<name>`` (step 0), plus
each model's own ``train/*`` curves.
"""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import torch

__all__ = ["MODELS", "DEFAULT_MODELS", "reproduce", "log_sweeps"]

#: model name -> packaged config name
MODELS = {"reservoir": "reservoir", "reservoir-paper": "reservoir-paper", "esn": "esn",
          "mlp": "mlp", "rnn": "rnn"}
DEFAULT_MODELS = ("reservoir", "reservoir-paper", "esn", "mlp", "rnn")
#: --quick: tiny trainings and a reduced sweep, a smoke run of the whole pipeline
QUICK_OVERRIDES = {
    "reservoir": ["--trainer.max_epochs", "2", "--model.init_args.learn_cycles", "1",
                  "--model.init_args.n_reservoir", "100"],
    "reservoir-paper": ["--trainer.max_epochs", "2", "--model.init_args.learn_cycles", "1",
                        "--model.init_args.n_reservoir", "100"],
    "esn": ["--model.init_args.n_reservoir", "100"],
    "mlp": ["--trainer.max_epochs", "3"],
    "rnn": ["--trainer.max_epochs", "2"],
}
QUICK_RADII = (0.10, 0.20)
QUICK_LENGTHS = (0.05, 0.15)


def log_sweeps(writer: Any, rows: Iterable[dict], step_scale: float = 1000.0) -> None:
    """Log sweep rows as TensorBoard scalars (tags in the module docstring).

    Parameters
    ----------
    writer : torch.utils.tensorboard.SummaryWriter
        The writer.
    rows : iterable of dict
        Sweep rows (``torchrc.eval.sweeps.evaluate``).
    step_scale : float, default 1000.0
        The sweep parameter (m) times this is the scalar's step (mm).
    """
    for r in rows:
        step = int(round(r["parameter"] * step_scale)) if r["sweep"] in ("spatial", "tool") else 0
        writer.add_scalar(f"sweep/{r['sweep']}/{r['offset']}", r["error"], step)
    writer.flush()


def _summary_metrics(rows, model) -> dict:
    """The TensorBoard ``summary/<key>`` hparams metrics (``torchrc.eval.summaries``)."""
    from torchrc.eval.summaries import SPATIAL_20, SPATIAL_LE_15, TESTS, TOOL_15, TOOL_LE_10

    return {f"summary/{s.key}": s.stat(rows, model)[0]
            for s in (SPATIAL_LE_15, SPATIAL_20, TOOL_LE_10, TOOL_15, TESTS)}


def _flat_hparams(hp) -> dict:
    out = {}
    for k, v in dict(hp).items():
        out[k] = v if isinstance(v, (int, float, str, bool)) else json.dumps(v, default=str)
    return out


def _figures_to_tensorboard(tb_dir: Path, figures: dict, models) -> None:
    """Add each model's figures (and the shared ones) as images to its seed-0 run."""
    import matplotlib.image as mpimg
    from torch.utils.tensorboard import SummaryWriter

    for i, name in enumerate(models):
        w = SummaryWriter(str(tb_dir / name / "seed0"))
        for key, path in figures.items():
            own = key.endswith(f"_{name}") or (i == 0 and not any(key.endswith(f"_{m}") for m in models))
            if own or key in ("comparison", "fig4"):
                img = mpimg.imread(str(path))[..., :3]
                w.add_image(f"figures/{key}", img, 0, dataformats="HWC")
        w.close()


def _claim_hparams(logger, cli) -> None:
    """Write the run's ``hparams.yaml`` (what Lightning would write) through torchrc's atomic
    writer before training: it enters the output manifest the moment it exists, so even a killed
    run's copy is recognised and replaced by the rerun (Lightning never rewrites an existing one)."""
    from lightning.pytorch.core.saving import save_hparams_to_yaml

    from torchrc.paper.outputs import atomic_path

    dm = cli.datamodule
    hp = {**cli.model.hparams_initial, **(dm.hparams_initial if dm is not None else {})}
    with atomic_path(Path(logger.log_dir) / "hparams.yaml") as tmp:
        save_hparams_to_yaml(tmp, {k: v for k, v in hp.items() if k != "_class_path"})


def _train_one(job: dict, out: Path) -> dict:
    """One (model, seed) of the reproduction: build from its config, train, save
    ``<out>/checkpoints/<model>-seed<k>.ckpt``, then run every sweep (``_sweep_one``).

    Returns {"rows", "seconds", "model"} (``model`` None unless ``job["keep_model"]``). Runs the same
    here or as a task elsewhere (``torchrc.distributed.executor``, files written below ``out``).
    """
    from jsonargparse import lazy_instance
    from lightning.pytorch.loggers import TensorBoardLogger

    from torchrc.paper.outputs import atomic_path
    from torchrc.training import EpochBar, build

    name, seed, progress = job["name"], job["seed"], job["progress"]
    logger = lazy_instance(TensorBoardLogger, save_dir=str(out / "tb"), name=name,
                           version=f"seed{seed}", default_hp_metric=False)
    cli = build(job.get("config", MODELS[name]), job["overrides"], trainer_defaults={
        "logger": logger, "enable_checkpointing": False, "enable_progress_bar": False,
        "enable_model_summary": False, "callbacks": [EpochBar(f"{name} seed {seed}")]
        if progress else []})
    t0 = time.perf_counter()
    logger = cli.trainer.logger
    _claim_hparams(logger, cli)
    cli.trainer.fit(cli.model, cli.datamodule)
    seconds = time.perf_counter() - t0
    ckpt = out / "checkpoints" / f"{name}-seed{seed}.ckpt"
    ckpt.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(ckpt) as tmp:
        cli.trainer.save_checkpoint(tmp, weights_only=False)   # full: exact resume
    return _sweep_one(job, out, cli.model.eval(), seconds, logger)


def _sweep_one(job: dict, out: Path, model, seconds: float, logger=None) -> dict:
    """Every sweep of one trained (model, seed), logged to ``<out>/tb/<model>/seed<k>``."""
    from lightning.pytorch.loggers import TensorBoardLogger
    from tqdm.auto import tqdm

    from torchrc.eval.sweeps import evaluate

    name, seed, cases = job["name"], job["seed"], job["cases"]
    if logger is None:
        logger = TensorBoardLogger(save_dir=str(out / "tb"), name=name, version=f"seed{seed}",
                                   default_hp_metric=False)
    bar = tqdm(total=len(cases), desc=f"{name} seed {seed} sweeps", leave=False,
               disable=not job["progress"])
    r = evaluate(model, job["robot"], cases, name, seed, progress=bar)
    bar.close()
    log_sweeps(logger.experiment, r)
    logger.log_hyperparams(_flat_hparams(model.hparams), _summary_metrics(r, name))
    logger.experiment.add_scalar("summary/train_time_s", seconds, 0)
    logger.finalize("success")
    return {"rows": r, "seconds": seconds, "model": model if job["keep_model"] else None}


def reproduce(out: str | os.PathLike = "runs/paper", models: Iterable[str] = DEFAULT_MODELS,
              seeds: int = 3, quick: bool = False, progress: bool = True,
              echo: Callable[[str], object] = print, ablation: bool = False,
              overwrite: bool = False, hybrid: bool = True, robot: str = "asimo",
              threads: int | None = None, executor: Any = None) -> dict:
    """Run the whole reproduction.

    Parameters
    ----------
    out : str or os.PathLike, default "runs/paper"
        The output folder.
    models : iterable of str, default DEFAULT_MODELS
        Model kinds to train and evaluate.
    seeds : int, default 3
        Seeds per model.
    quick : bool, default False
        The quick presets (minutes, not the paper's figures).
    progress : bool, default True
        Show progress bars.
    echo : callable, default print
        Progress lines.
    ablation : bool, default False
        Also run the ablation table.
    overwrite : bool, default False
        Accept an output folder that is not a previous torchrc output (module docstring).
    hybrid : bool, default True
        Add the closed-loop section (``torchrc.paper.hybrid``: ``refinement.csv``).
    robot : str, default "asimo"
        A shipped robot name or robot.yaml (any folder; the robot is its ``name``); data and
        sweeps in its workspace.
    threads : int, optional
        Intra-op threads (``torchrc.threads``).
    executor : SerialExecutor or RayExecutor, optional
        Run the (model, seed) trainings and their sweeps as tasks
        (``torchrc.distributed.make_executor``); ``None``: one after another here. Same rows
        either way.

    Returns
    -------
    dict
        ``{"rows", "timings", "out", "wall_s"}``.
    """
    from torchrc.threads import threads_scope

    with threads_scope(threads):
        return _reproduce(out, models, seeds, quick, progress, echo, ablation, overwrite, hybrid,
                          robot, executor)


def _reproduce(out, models, seeds, quick, progress, echo, ablation, overwrite, hybrid, robot,
               executor=None):
    t_start = time.perf_counter()
    out = Path(out)
    models = list(models)
    unknown = [m for m in models if m not in MODELS]
    if unknown:
        raise KeyError(f"unknown model(s) {unknown}; known models are {sorted(MODELS)}")
    if not models:
        raise ValueError("no models given")
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ValueError(f"--seeds must be a positive integer, got {seeds!r}")
    from torchrc.paper.figures.paper import figure_files
    from torchrc.paper.outputs import OutputFolder
    from torchrc.robot.load import robot_identity, robot_spec

    identity = robot_identity(robot)
    robot = robot_spec(robot)      # a robot.yaml as an absolute path: checkpoints load anywhere

    planned = (["rows.csv", "report.md"]
               + [f"checkpoints/{n}-seed{k}.ckpt" for n in models for k in range(seeds)]
               + [f"figures/{f}" for f in figure_files(models)]
               + [f"tb/{n}/seed{k}/hparams.yaml" for n in models for k in range(seeds)]
               + (["ablation/rows.csv", "ablation/ablation.md"] if ablation else [])
               + (["refinement.csv", "figures/refinement.png"] if hybrid else [])
               + (["adaptation.csv", "figures/adaptation.png"]
                  if hybrid and identity == "asimo" and {"reservoir", "rnn"} & set(models)
                  else []))
    stash = _resumable(out)
    with OutputFolder(out, "torchrc reproduce", overwrite=overwrite, planned=planned):
        (out / "checkpoints").mkdir(exist_ok=True)
        (out / "figures").mkdir(exist_ok=True)
        return _run(out, models, seeds, quick, progress, echo, ablation, t_start, hybrid, robot,
                    identity, stash, executor)


#: the record of saved checkpoints that lets a rerun continue (module docstring)
RESUME = "resume.json"


def _resumable(out: Path) -> dict:
    """{checkpoint name: (bytes, record)} of a stopped run's folder (a torchrc output without
    report.md), read before the output folder clears the previous run's files; {} otherwise."""
    from torchrc.paper.outputs import MANIFEST

    rec = out / RESUME
    if not (out / MANIFEST).is_file() or (out / "report.md").exists() or not rec.is_file():
        return {}
    try:
        entries = json.loads(rec.read_text())
    except (OSError, ValueError):
        return {}
    stash = {}
    for name, entry in (entries.items() if isinstance(entries, dict) else ()):
        f = out / "checkpoints" / name
        if isinstance(entry, dict) and f.is_file() and not f.is_symlink():
            stash[name] = (f.read_bytes(), entry)
    return stash


def _resume_key(config: str, overrides: list, seed: int, identity: str) -> dict:
    return {"config": config, "overrides": [str(o) for o in overrides], "seed": seed,
            "robot": identity}


def _reuse(stash: dict, ckpt: Path, key: dict):
    """The model of a stashed checkpoint recorded with ``key`` (written back to ``ckpt``) and its
    recorded training time, or None (no such checkpoint, another key, or a file that fails the
    checkpoint checks)."""
    from torchrc.models.checkpoint import load_model
    from torchrc.paper.outputs import atomic_path

    data, entry = stash.get(ckpt.name, (None, {}))
    if data is None or entry.get("key") != key:
        return None
    with atomic_path(ckpt) as tmp:
        tmp.write_bytes(data)
    try:
        return load_model(ckpt), float(entry.get("train_s", float("nan")))
    except (ValueError, OSError):
        ckpt.unlink()
        return None


def _config_for(name: str, identity: str, echo) -> str:
    """The config of model ``name`` on robot ``identity``: its per-robot preset
    (``torchrc/configs/presets/<robot>/<config>.yaml``) where one ships, else the packaged one."""
    from torchrc.configs.presets import preset_path
    from torchrc.robot.description import shipped_robots

    path = preset_path(MODELS[name], identity) if identity in shipped_robots() else None
    if path is None:
        return MODELS[name]
    echo(f"      {name}: the {identity} preset {path.parent.name}/{path.name}")
    return str(path)


def _run(out: Path, models: list, seeds: int, quick: bool, progress: bool, echo, ablation: bool,
         t_start: float, hybrid: bool = True, robot: str = "asimo", identity: str = "asimo",
         stash: dict | None = None, executor=None) -> dict:
    from tqdm.auto import tqdm

    from torchrc.data import placement, training_set
    from torchrc.eval.sweeps import all_cases, evaluate, reference
    from torchrc.models import load_model
    from torchrc.models.ensemble import Ensemble
    from torchrc.paper.outputs import atomic_write_text
    from torchrc.robot.load import load_robot
    from torchrc.training import seed_overrides

    robot_name = str(robot)
    robot = load_robot(robot_name)
    ws = placement(robot)
    robot_args = ([] if identity == "asimo" else
                  [f"--model.init_args.robot={robot_name}", f"--data.init_args.robot={robot_name}"])
    echo("[1/4] training set (4 offsets x 256 samples, cached) ...")
    t0 = time.perf_counter()
    ts = training_set(robot)
    echo(f"      {len(ts)} samples, controller residual max {ts.residual.max() * 1000:.3f} mm "
         f"({'cache' if ts.from_cache else f'generated in {time.perf_counter() - t0:.1f} s'})")
    cases = all_cases(QUICK_RADII, QUICK_LENGTHS, ws=ws) if quick else all_cases(ws=ws)
    echo(f"[2/4] controller ground truth on {len(cases)} sweep cases (cached on disk) ...")
    rows, ref_q = reference(cases, robot)

    echo(f"[3/4] training {len(models)} model(s) x {seeds} seed(s) and running the sweeps ...")
    timings: dict[str, list[float]] = {}
    first: dict[str, object] = {}
    members: dict[str, list] = {}
    ensembles: list[str] = []
    stash = stash or {}
    record: dict = {}
    jobs = []
    for name in models:
        config = _config_for(name, identity, echo)
        for seed in range(seeds):
            # the config's ModelCheckpoint is dropped: reproduce saves <model>-seed<k>.ckpt itself
            overrides = (seed_overrides(config, seed) + ["--trainer.callbacks=[]"] + robot_args
                         + (QUICK_OVERRIDES.get(name, []) if quick else []))
            jobs.append({"name": name, "seed": seed, "quick": quick, "robot": robot,
                         "overrides": overrides, "cases": cases, "config": config,
                         "key": _resume_key(config, overrides, seed, identity),
                         "progress": progress and executor is None,
                         "keep_model": executor is None})

    def remember(job: dict, seconds: float) -> None:   # what lets a stopped run continue
        record[f"{job['name']}-seed{job['seed']}.ckpt"] = {"key": job["key"], "train_s": seconds}
        atomic_write_text(out / RESUME, json.dumps(record, indent=1))

    results: dict[int, dict] = {}
    todo = []
    for i, job in enumerate(jobs):
        ckpt = out / "checkpoints" / f"{job['name']}-seed{job['seed']}.ckpt"
        reused = _reuse(stash, ckpt, job["key"])
        if reused is None:
            todo.append(i)
            continue
        echo(f"      {job['name']} seed {job['seed']}: reusing {ckpt.name} of the stopped run")
        results[i] = _sweep_one({**job, "keep_model": True}, out, *reused)
        remember(job, reused[1])
    if executor is None:   # the serial path: one job after another, here
        for i in todo:
            results[i] = _train_one(jobs[i], out)
            remember(jobs[i], results[i]["seconds"])
    elif todo:             # independent (model, seed) jobs as tasks; their files come back to out
        bar = tqdm(total=len(todo), desc=f"trainings on {executor.workers} workers",
                   disable=not progress)
        done = executor.map(_train_one, [jobs[i] for i in todo], out=out,
                            progress=lambda: bar.update(1))
        bar.close()
        for i, res in zip(todo, done):
            results[i] = res
            remember(jobs[i], res["seconds"])
    for i, job in enumerate(jobs):
        name, res = job["name"], results[i]
        model = res["model"] or load_model(out / "checkpoints" / f"{name}-seed{job['seed']}.ckpt")
        rows += res["rows"]
        timings.setdefault(name, []).append(res["seconds"])
        first.setdefault(name, model)
        members.setdefault(name, []).append(model)
        if seeds > 1 and job["seed"] == seeds - 1:  # the seeds' networks answering together
            ens = f"{name}-ensemble"
            rows += evaluate(Ensemble(members[name]), robot, cases, ens, 0)
            ensembles.append(ens)

    echo("[4/4] figures and report ...")
    from torchrc.paper.figures.paper import write_figures
    from torchrc.paper.report import write_csv, write_report

    write_csv(rows, out / "rows.csv")
    figures = write_figures(out / "figures", robot, rows, first, ref_q, ts, models)
    _figures_to_tensorboard(out / "tb", figures, models)
    ablation_md = None
    if ablation:
        from torchrc.paper.ablation import VARIANTS
        from torchrc.paper.ablation import run as run_ablation

        echo(f"      ablation: {len(VARIANTS)} variants x {seeds} seeds ...")
        ablation_md = run_ablation(out / "ablation", seeds, echo=lambda *a: None)
    hybrid_md = None
    if hybrid:
        from torchrc.paper.hybrid import hybrid_section

        hybrid_md, _, _ = hybrid_section(out, robot, first, cases, progress=progress, echo=echo)
        if identity == "asimo":   # the demonstration cases are in this robot's workspace
            from torchrc.paper.hybrid import adaptation_section, speed_section

            adapt_md, _ = adaptation_section(out, robot, first, revs=2 if quick else 20,
                                             echo=echo)
            hybrid_md += "\n" + adapt_md
            if "reservoir" in first:
                hybrid_md += "\n" + speed_section(robot, first["reservoir"])
    wall = time.perf_counter() - t_start
    write_report(out / "report.md", rows, models + ensembles, timings, figures, seeds=seeds,
                 quick=quick,
                 wall_s=wall, machine=f"{platform.machine()}, {torch.get_num_threads()} threads",
                 ablation=ablation_md, hybrid=hybrid_md)
    return {"rows": rows, "timings": timings, "out": out, "wall_s": wall,
            "models": models + ensembles}
