"""Scale-out with the real engines, on this machine only (127.0.0.1): Optuna studies on SQLite and
on a PostgreSQL server started here, trials and reproduce trainings as Ray tasks on one small
local cluster shared by the module (Ray starts slowly), a worker killed mid-study, two tune
processes on one study, an interrupted and resumed study, and reproduce through Ray equal to the
serial run byte for byte."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import optuna  # the extra torchrc[distributed] is part of dev: CI runs these tests
import pytest
import torch
import yaml

from torchrc.cli import main
from torchrc.distributed.executor import SerialExecutor
from torchrc.distributed.holdout import (
    HOLD,
    HoldoutData,
    Objective,
    Split,
    extrapolating_folds,
    holdout_score,
    train_index,
)
from torchrc.distributed.space import load_space
from torchrc.distributed.study import tune
from torchrc.errors import (
    ClusterError,
    ExtraNotInstalledError,
    SearchSpaceError,
    StorageError,
    StudyMismatchError,
)

REPO = Path(__file__).resolve().parents[1]
#: a tiny reservoir study: 2 epochs of a 30-neuron network (seconds per trial)
TINY = {"seeds": [0],
        "fixed": {"model.init_args.n_reservoir": 30, "model.init_args.learn_cycles": 1,
                  "trainer.max_epochs": 2},
        "params": {"model.init_args.input_gain": {"type": "float", "low": 0.03, "high": 0.3,
                                                  "log": True},
                   "model.init_args.bpdc_lr.1": {"type": "float", "low": 0.003, "high": 0.1,
                                                 "log": True}},
        "sampler": {"n_startup_trials": 2}, "pruner": {"n_startup_trials": 2}}


def _space(tmp_path, **changes) -> Path:
    spec = {**TINY, **changes}
    path = tmp_path / "space.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


def _states(storage: str, study: str) -> dict[str, int]:
    s = optuna.load_study(study_name=study, storage=storage)
    out: dict[str, int] = {}
    for t in s.get_trials(deepcopy=False):
        out[t.state.name] = out.get(t.state.name, 0) + 1
    return out


def _finished(storage: str, study: str) -> int:
    c = _states(storage, study)
    return c.get("COMPLETE", 0) + c.get("PRUNED", 0)


# ------------------------------------------------------------------------ search spaces
@pytest.mark.parametrize("config", ["reservoir", "mlp", "rnn", "esn", "esn-mackey-glass",
                                    "esn-narma10"])
def test_packaged_spaces_load_against_their_configs(config):
    sp = load_space(config)
    assert sp.params and set(sp.distributions()) == set(sp.params)
    cfg = sp.apply({k: p.distribution().to_external_repr(p.distribution().to_internal_repr(
        p.choices[0] if p.type == "categorical" else p.low)) for k, p in sp.params.items()})
    base = sp.base_config()
    if "task" in cfg:   # an echo-state task: the reservoir and readout vary, the data do not
        assert cfg["task"] == base["task"]
    else:
        assert cfg["model"]["class_path"] == base["model"]["class_path"]
    assert sp.default_values().keys() == sp.params.keys()


def test_every_packaged_space_is_tested():
    from torchrc.distributed.space import SPACE_DIR

    assert {p.stem for p in SPACE_DIR.glob("*.yaml")} == {
        "reservoir", "mlp", "rnn", "esn", "esn-mackey-glass", "esn-narma10"}


def test_space_sets_list_items_and_decodes_list_choices(tmp_path):
    sp = load_space("mlp", _space(tmp_path, fixed={}, params={
        "model.init_args.hidden": {"type": "categorical", "choices": [[16], [32, 32]]}}))
    assert sp.params["model.init_args.hidden"].distribution().choices == ("[16]", "[32, 32]")
    assert sp.apply({"model.init_args.hidden": "[32, 32]"})["model"]["init_args"]["hidden"] == [32, 32]
    sp = load_space("reservoir", _space(tmp_path))
    cfg = sp.apply({"model.init_args.bpdc_lr.1": 0.05, "model.init_args.input_gain": 0.2},
                   robot="talos")
    m = cfg["model"]["init_args"]
    assert m["bpdc_lr"] == [0.25, 0.05] and m["input_gain"] == 0.2 and m["n_reservoir"] == 30
    assert m["robot"] == "talos" and cfg["data"]["init_args"]["robot"] == "talos"
    assert cfg["trainer"]["max_epochs"] == 2


@pytest.mark.parametrize("change, message", [
    ({"params": {"model.init_args.no_such_arg": {"type": "float", "low": 0, "high": 1}}},
     "unknown key 'model.init_args.no_such_arg'"),
    ({"params": {"model.init_args.bpdc_lr.5": {"type": "float", "low": 0, "high": 1}}},
     "item 5"),
    ({"params": {"model.init_args.eps": {"type": "float", "low": 1, "high": 0}}}, "low < high"),
    ({"params": {"model.init_args.eps": {"type": "float", "low": 0, "high": 1, "log": True}}},
     "log range needs low > 0"),
    ({"params": {"model.init_args.eps": {"type": "gauss"}}}, "type: float|int|categorical"),
    ({"params": {"model.init_args.eps": {"type": "float", "low": 0, "high": 1, "lo": 3}}},
     "unknown option"),
    ({"seeds": []}, "seeds must be"),
    ({"budget": 3}, "unknown key(s) ['budget']"),
    ({"pruner": {"patience": 3}}, "unknown pruner option"),
    ({"fixed": {"model.init_args.input_gain": 0.1}}, "both fixed and varied"),
])
def test_bad_search_space_is_one_clear_error(tmp_path, change, message):
    with pytest.raises(SearchSpaceError, match=None) as err:
        load_space("reservoir", _space(tmp_path, **change))
    assert message in str(err.value), str(err.value)


def test_a_state_range_not_in_the_yaml_is_a_known_parameter(tmp_path):
    sp = load_space("reservoir", _space(tmp_path, params={
        "model.init_args.state_range": {"type": "float", "low": 0.05, "high": 0.2}}))
    assert "model.init_args.state_range" in sp.params


# ------------------------------------------------------------------------ the objective
def test_holdout_split_and_score_leave_training_untouched():
    from torchrc.training import build

    assert train_index(1024, 256).tolist()[:3] == [0, 1, 2]
    assert len(train_index(1024, 256)) == 4 * (256 - HOLD)
    assert not set(train_index(1024, 256).tolist()) & set(range(256 - HOLD, 256))
    cli = build("mlp", ["--trainer.max_epochs=1", "--model.init_args.hidden=[8]",
                        "--trainer.logger=false", "--trainer.callbacks=[]",
                        "--trainer.enable_checkpointing=false",
                        "--trainer.enable_progress_bar=false"])
    data = HoldoutData(cli.datamodule)
    assert data.u.shape == (4 * (256 - HOLD), 12) and data.u_all.shape == (1024, 12)
    torch.testing.assert_close(data.u[: 256 - HOLD], data.u_all[: 256 - HOLD])
    model = cli.model.train()
    state = torch.get_rng_state()
    score = holdout_score(model, data.u_all, data.segment_length)
    assert model.training and torch.equal(state, torch.get_rng_state())
    # independent check: the eq. (6) error of predict on the last tail, by hand
    from torchrc.data.inputs import split_inputs
    from torchrc.robot.metrics import tool_tip_distances

    errs = []
    for k in range(256 - HOLD, 1024, 256):
        t, o = split_inputs(data.u_all[k: k + HOLD])
        errs.append(tool_tip_distances(model.robot, model.predict(t, o), t, o).mean())
    assert score == pytest.approx(float(torch.stack(errs).mean()), rel=1e-12)


def test_offset_out_leaves_each_fold_out_and_defaults_to_the_extrapolating_one():
    from torchrc.data import training_set

    ts = training_set()
    names, n = list(ts.names), ts.segment_length
    assert names == ["default", "x-off", "y-off", "z-off"] and n == 256
    # x-off, y-off, z-off are the only tools that vary x, y, z: only 'default' can go
    assert extrapolating_folds(names, ts.offsets[::n]) == ["default"]
    [auto] = Objective.parse("offset-out").splits(names, n, ts.offsets[::n])
    assert auto.name == "default" and auto.chunks == ((0, 256),)
    assert auto.train.tolist() == list(range(256, 1024))
    splits = Objective.parse({"kind": "offset-out", "folds": ["z-off", "x-off"]}).splits(names, n)
    assert [s.name for s in splits] == ["z-off", "x-off"]
    assert splits[0].train.tolist() == list(range(768)) and splits[0].chunks == ((768, 1024),)
    assert splits[1].train.tolist() == list(range(256)) + list(range(512, 1024))
    # two tools along x and one along y: either x tool can go, the y tool cannot
    o = torch.zeros(3, 2, 3)
    o[0, 1, 0], o[1, 1, 0], o[2, 1, 1] = 0.05, 0.10, 0.05
    assert extrapolating_folds(["a", "b", "c"], o) == ["a", "b"]
    [hold] = Objective().splits(names, n)
    assert hold.train.tolist() == train_index(1024, n).tolist()
    assert hold.chunks == tuple((k + n - HOLD, k + n) for k in range(0, 1024, n))


@pytest.mark.parametrize("spec, message", [
    ("nope", "unknown objective 'nope'"), ("holdout:x-off", "takes no folds"),
    ({"kind": "offset-out", "folds": "x-off"}, "folds must be a list"),
    ({"kind": "offset-out", "fold": ["x-off"]}, "needs 'holdout'"),
])
def test_a_bad_objective_is_one_clear_error(tmp_path, spec, message):
    with pytest.raises(SearchSpaceError) as err:
        load_space("reservoir", _space(tmp_path, objective=spec))
    assert message in str(err.value), str(err.value)
    with pytest.raises(SearchSpaceError, match="not training offsets"):
        Objective.parse("offset-out:w-off").splits(["default", "x-off"], 256)


def test_an_offset_out_trial_scores_the_left_out_tool_as_a_sweep_predicts(tmp_path):
    """The trial's value, against the same network trained by hand on the other three tools and
    run through ``predict`` on the left-out tool's whole pattern."""
    from torchrc.data.inputs import split_inputs
    from torchrc.distributed.objective import evaluate_config
    from torchrc.robot.metrics import tool_tip_distances
    from torchrc.training import build, seed_overrides

    cfg = yaml.safe_load((REPO / "torchrc" / "configs" / "reservoir.yaml").read_text())
    cfg["model"]["init_args"].update(n_reservoir=30, learn_cycles=1)
    cfg["trainer"].update(max_epochs=2, callbacks=[])
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(cfg))
    res = evaluate_config(path, "asimo", "offset-out:x-off", seeds=(1,))
    assert res["state"] == "complete" and res["splits"] == ["x-off"]
    cli = build(path, seed_overrides(path, 1) + ["--trainer.logger=false",
                                                  "--trainer.enable_checkpointing=false",
                                                  "--trainer.enable_progress_bar=false"])
    keep = torch.cat([torch.arange(0, 256), torch.arange(512, 1024)])   # all but x-off
    data = HoldoutData(cli.datamodule, Split("x-off", keep, ((256, 512),)))
    torch.testing.assert_close(data.d, cli.datamodule.d[keep])
    cli.trainer.fit(cli.model, datamodule=data)
    t, o = split_inputs(cli.datamodule.u[256:512])
    want = tool_tip_distances(cli.model.robot, cli.model.predict(t, o), t, o).mean()
    assert res["value"] == pytest.approx(float(want), rel=1e-9)
    assert res["value"] == res["scores"][0]


def test_a_study_keeps_its_objective(tmp_path):
    space = _space(tmp_path, fixed={**TINY["fixed"], "trainer.max_epochs": 1})
    res = tune("reservoir", trials=1, space=space, out=tmp_path / "t", executor=SerialExecutor(),
               progress=False, sampler_seed=0, objective="offset-out")
    assert res.objective == "offset-out" and res.complete == 1
    head = res.best_config.read_text().splitlines()
    assert "leave-one-offset-out" in head[1], head[1]
    url = f"sqlite:///{(tmp_path / 't' / 'optuna.db').resolve()}"
    with pytest.raises(StudyMismatchError, match="offset-out objective, not holdout"):
        tune("reservoir", trials=2, space=space, storage=url, executor=SerialExecutor(),
             progress=False)
    assert _finished(url, "reservoir-asimo") == 1


# ------------------------------------------------------------------------ echo-state tasks
RC_TINY = {"seeds": [0, 1],
           "fixed": {"reservoir.n_reservoir": 40, "task.args.n": 1601, "task.washout": 100},
           "params": {"reservoir.spectral_radius": {"type": "float", "low": 0.5, "high": 1.5},
                      "readout.alpha": {"type": "float", "low": 1e-10, "high": 1e-4,
                                        "log": True}},
           "sampler": {"n_startup_trials": 3}}


def test_an_esn_study_scores_the_validation_nrmse_and_never_reads_the_test_part(
        tmp_path, monkeypatch):
    import torchrc
    import torchrc.datasets
    from torchrc.metrics import nrmse
    from torchrc.readouts import Ridge

    real = torchrc.datasets.mackey_glass

    def poisoned(n, **kw):   # the test part (the last 20 %) is NaN: a search that read it fails
        x = real(n, **kw).copy()
        x[int(round(0.8 * (n - 1))) + 1:] = float("nan")
        return x

    monkeypatch.setattr(torchrc.datasets, "mackey_glass", poisoned)
    space = tmp_path / "space.yaml"
    space.write_text(yaml.safe_dump(RC_TINY))
    res = tune("esn-mackey-glass", trials=3, space=space, out=tmp_path / "t",
               executor=SerialExecutor(), progress=False, sampler_seed=0)
    assert res.study == "esn-mackey-glass" and res.objective == "validation-nrmse"
    assert res.complete == 3 and res.best_value > 0
    best = yaml.safe_load(res.best_config.read_text())
    assert "validation NRMSE" in res.best_config.read_text().splitlines()[1]
    assert best["reservoir"]["spectral_radius"] == res.best_params["reservoir.spectral_radius"]
    assert best["reservoir"]["n_reservoir"] == 40 and best["task"]["args"]["n"] == 1601
    # by hand: fit on the first 75 % of the training part, NRMSE on its last 25 %
    x = torch.as_tensor(real(1601, tau=17, h=0.1, dt=1.0))
    u, y = x[:-1, None], x[1:, None]
    n_train = round(0.8 * 1600)
    a = n_train - round(0.25 * n_train)
    scores = []
    for seed in (0, 1):
        net = torchrc.Reservoir(1, 1, dtype=torch.float64, **{**best["reservoir"], "seed": seed})
        torchrc.rc.fit(net, u[:a], y[:a], readout=Ridge(best["readout"]["alpha"]), washout=100)
        scores.append(nrmse(torchrc.rc.predict(net, u[a:n_train]), y[a:n_train]))
    assert res.best_value == pytest.approx(sum(scores) / 2, rel=1e-9)
    with pytest.raises(SearchSpaceError, match="validation NRMSE"):
        tune("esn-mackey-glass", trials=4, space=space, out=tmp_path / "t",
             executor=SerialExecutor(), progress=False, objective="offset-out")


def test_a_bad_task_config_is_one_clear_error(tmp_path):
    from torchrc.distributed.rc_task import load_series, split_sizes

    with pytest.raises(SearchSpaceError, match="not a torchrc.datasets generator"):
        load_series({"task": {"dataset": "no_such"}})
    with pytest.raises(SearchSpaceError, match="unknown key"):
        load_series({"task": {"dataset": "narma", "epochs": 3}})
    with pytest.raises(SearchSpaceError, match="fraction"):
        split_sizes({"task": {"dataset": "narma", "train": 1.5}}, 100)
    with pytest.raises(SearchSpaceError, match="no fit or validation part"):
        split_sizes({"task": {"dataset": "narma", "washout": 90}}, 100)
    from torchrc.distributed.space import config_file

    with pytest.raises(KeyError, match="echo-state tasks"):
        config_file("esn-no-such-task")


# ------------------------------------------------------------------------ studies (no Ray)
def test_serial_study_writes_a_fit_config_resumes_and_refuses_another_kind(tmp_path, capsys):
    space = _space(tmp_path)
    res = tune("reservoir", trials=3, space=space, out=tmp_path / "t", executor=SerialExecutor(),
               progress=False, sampler_seed=0)
    url = f"sqlite:///{(tmp_path / 't' / 'optuna.db').resolve()}"
    assert res.complete + res.pruned == 3 and res.ran == 3 and res.storage == url
    best = yaml.safe_load(res.best_config.read_text())
    head = res.best_config.read_text().splitlines()[0]
    assert "study 'reservoir-asimo'" in head and url in head
    assert best["model"]["init_args"]["input_gain"] == pytest.approx(
        res.best_params["model.init_args.input_gain"])
    study = optuna.load_study(study_name="reservoir-asimo", storage=url)
    assert study.best_value == pytest.approx(res.best_value)
    assert all(t.user_attrs["driver"] for t in study.trials)
    # the written config trains with `torchrc fit --config`
    assert main(["fit", "--config", str(res.best_config), "--trainer.default_root_dir",
                 str(tmp_path / "fit"), "--trainer.enable_progress_bar", "false",
                 "--trainer.max_epochs", "1"]) == 0
    # rerunning continues the study: 3 finished + 1 more, the first three unchanged
    before = [(t.number, t.params, t.value) for t in study.trials]
    res2 = tune("reservoir", trials=4, space=space, out=tmp_path / "t",
                executor=SerialExecutor(), progress=False)
    assert res2.ran == 1 and _finished(url, "reservoir-asimo") == 4
    after = optuna.load_study(study_name="reservoir-asimo", storage=url).trials
    assert [(t.number, t.params, t.value) for t in after[:3]] == before
    # another model kind in the same study: one clear line, nothing lost
    capsys.readouterr()
    assert main(["tune", "--config", "mlp", "--study", "reservoir-asimo", "--storage", url,
                 "--trials", "5", "--no-progress", "--out", str(tmp_path / "t")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "tunes reservoir" in err and "not mlp" in err
    assert _finished(url, "reservoir-asimo") == 4
    with pytest.raises(StudyMismatchError):
        tune("reservoir", robot="talos", study="reservoir-asimo", storage=url, trials=5,
             space=space, executor=SerialExecutor(), progress=False)


def test_enqueued_default_is_the_first_trial_and_trials_train_on_the_asked_threads(
        tmp_path, monkeypatch):
    from torchrc.distributed import objective

    seen = []
    original = objective.build_trial

    def spy(*args, **kw):   # what a trial trains with, inside the worker
        seen.append(torch.get_num_threads())
        return original(*args, **kw)

    monkeypatch.setattr(objective, "build_trial", spy)
    before = torch.get_num_threads()
    want = 2 if before != 2 else 1
    res = tune("reservoir", trials=2, space=_space(tmp_path), out=tmp_path / "t",
               executor=SerialExecutor(), progress=False, enqueue_default=True, threads=want)
    assert res.ran == 2 and seen == [want, want] and torch.get_num_threads() == before
    first = optuna.load_study(study_name="reservoir-asimo",
                              storage=res.storage).trials[0]
    shipped = yaml.safe_load((REPO / "torchrc/configs/reservoir.yaml").read_text())
    assert first.user_attrs["torchrc_default"] is True
    assert first.params == {"model.init_args.input_gain": shipped["model"]["init_args"]["input_gain"],
                            "model.init_args.bpdc_lr.1": shipped["model"]["init_args"]["bpdc_lr"][1]}
    # continuing the study enqueues nothing more
    tune("reservoir", trials=3, space=_space(tmp_path), out=tmp_path / "t",
         executor=SerialExecutor(), progress=False, enqueue_default=True)
    trials = optuna.load_study(study_name="reservoir-asimo", storage=res.storage).trials
    assert [bool(t.user_attrs.get("torchrc_default")) for t in trials] == [True, False, False]


def test_a_default_outside_its_range_cannot_be_enqueued(tmp_path):
    sp = load_space("reservoir", _space(tmp_path, params={
        "model.init_args.input_gain": {"type": "float", "low": 0.2, "high": 0.3}}))
    with pytest.raises(SearchSpaceError, match="input_gain=0.1 .* outside the searched range"):
        sp.default_values()


@pytest.mark.skipif(threading.current_thread() is not threading.main_thread(),
                    reason="signal handlers are installed in the main thread only")
def test_the_study_handler_only_records_a_signal_and_the_trial_stops_at_a_safe_point(tmp_path):
    """A signal must not raise inside the running serial trial (it surfaced in SQLAlchemy's
    session bookkeeping or in a finalizer and was wedged or dropped): the handler records it, and
    the trial raises at its next safe point, here its first, before anything is built."""
    from torchrc.distributed import trial_stop
    from torchrc.distributed.objective import TrialJob, run_trial
    from torchrc.distributed.study import _StopFlag
    from torchrc.errors import RunInterrupted

    before = signal.getsignal(signal.SIGTERM)
    with _StopFlag() as stop:
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(100):          # the Python-level handler runs at the next bytecode
            if stop.signum is not None:
                break
            time.sleep(0.01)
        assert stop.signum == signal.SIGTERM and trial_stop.requested() == signal.SIGTERM
        job = TrialJob(load_space("reservoir", _space(tmp_path)), {"model.init_args.input_gain":
                       0.1, "model.init_args.bpdc_lr.1": 0.01}, "asimo")
        with pytest.raises(RunInterrupted) as info:
            run_trial(job)
        assert info.value.signum == signal.SIGTERM
    assert trial_stop.requested() is None and signal.getsignal(signal.SIGTERM) is before
    trial_stop.check()   # no request left: passes


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_a_serial_tune_cleanly(tmp_path, sig):
    out = tmp_path / "t"
    url = f"sqlite:///{(out / 'optuna.db').resolve()}"
    cmd = [sys.executable, "-m", "torchrc.cli", "tune", "--serial", "--space",
           str(_space(tmp_path)), "--out", str(out), "--trials", "200", "--no-progress"]
    proc = subprocess.Popen(cmd, cwd=REPO, env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if _finished(url, "reservoir-asimo") >= 1:
                break
        except Exception:   # not created yet
            pass
        time.sleep(0.2)
    assert proc.poll() is None, proc.communicate()[1].decode()[-2000:]
    proc.send_signal(sig)
    stdout, stderr = (x.decode() for x in proc.communicate(timeout=120))
    assert proc.returncode == 128 + sig, stderr[-2000:]
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "rerun the same command to continue" in lines[0], stderr[-2000:]
    assert signal.Signals(sig).name in lines[0]
    trials = optuna.load_study(study_name="reservoir-asimo", storage=url).trials
    assert "RUNNING" not in {t.state.name for t in trials}
    failed = [t for t in trials if t.state.name == "FAIL"]
    assert all(t.user_attrs.get("error") == "interrupted" for t in failed)
    assert 1 <= _finished(url, "reservoir-asimo") < 200


def _open_at_barrier(url, barrier, results):
    from torchrc.distributed.storage import open_storage

    barrier.wait()
    try:
        open_storage(url)
        results.put("ok")
    except Exception as exc:   # noqa: BLE001 - reported to the parent
        results.put(f"{type(exc).__name__}: {exc}")


def test_processes_opening_one_new_storage_at_once_all_succeed(tmp_path):
    """Six processes open the same new SQLite study file at the same instant (two `torchrc tune`
    started together, or a dashboard opened while a study starts). Optuna creates the schema
    without a lock, so all but one used to fail with "table ... already exists" or a unique
    constraint error on its version row (45 of 60 opens in 10 rounds before the retry)."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    for r in range(3):
        url = f"sqlite:///{tmp_path / f'race{r}.db'}"
        barrier, results = ctx.Barrier(6), ctx.Queue()
        procs = [ctx.Process(target=_open_at_barrier, args=(url, barrier, results))
                 for _ in range(6)]
        for p in procs:
            p.start()
        for p in procs:
            p.join(120)
        got = [results.get(timeout=5) for _ in procs]
        assert got == ["ok"] * 6, got


def test_bad_storage_and_address_are_one_clear_line(tmp_path, capsys):
    with pytest.raises(StorageError, match="cannot open the study storage"):
        tune("reservoir", storage="postgresql://nobody@127.0.0.1:1/none", trials=1,
             space=_space(tmp_path), executor=SerialExecutor(), progress=False)
    with pytest.raises(StorageError, match="SQLAlchemy URL"):
        tune("reservoir", storage="study.db", trials=1, space=_space(tmp_path),
             executor=SerialExecutor(), progress=False)
    from torchrc.distributed.executor import _check_address

    free = socket.socket()
    free.bind(("127.0.0.1", 0))
    port = free.getsockname()[1]
    free.close()
    with pytest.raises(ClusterError, match=f"no Ray cluster answers at 127.0.0.1:{port}"):
        _check_address(f"127.0.0.1:{port}", timeout=2)
    assert main(["reproduce", "--quick", "--address", f"127.0.0.1:{port}",
                 "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no Ray cluster answers" in err
    assert not (tmp_path / "r").exists()
    assert main(["tune", "--space", str(tmp_path / "missing.yaml"), "--no-progress",
                 "--out", str(tmp_path / "t2")]) == 2
    assert "search space not found" in capsys.readouterr().err


def test_missing_extra_names_it_and_the_serial_path_imports_no_ray():
    from torchrc.distributed.extra import require

    with pytest.raises(ExtraNotInstalledError, match=r"pip install 'torchrc\[distributed\]'"):
        require("torchrc_no_such_module", "torchrc tune")
    code = ("import sys; from torchrc.cli import main; "
            "rc = main(['reproduce', '--models', 'nope', '--no-progress']); "
            "assert rc == 2, rc; bad = {'ray', 'optuna'} & set(sys.modules); "
            "assert not bad, bad; import torchrc.distributed; "
            "assert not {'ray', 'optuna'} & set(sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=REPO, timeout=300,
                   capture_output=True)


# ------------------------------------------------------------------------ PostgreSQL
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def postgres():
    """A real PostgreSQL server in a temporary folder on 127.0.0.1 (Debian's initdb/pg_ctl)."""
    initdb = shutil.which("initdb") or next(iter(sorted(Path("/usr/lib/postgresql").glob(
        "*/bin/initdb"))), None)
    if initdb is None:
        pytest.skip("PostgreSQL (initdb, pg_ctl) not installed: apt-get install postgresql")
    bindir = Path(os.path.realpath(initdb)).parent
    run_as: list[str] = []
    data = Path(tempfile.mkdtemp(prefix="torchrc-pg-"))
    if os.geteuid() == 0:   # PostgreSQL refuses to run as root: run it as the postgres user
        if shutil.which("runuser") is None:
            pytest.skip("running as root without runuser: cannot start PostgreSQL")
        try:
            import pwd
            pw = pwd.getpwnam("postgres")
        except KeyError:
            pytest.skip("running as root and there is no 'postgres' user to run PostgreSQL")
        os.chown(data, pw.pw_uid, pw.pw_gid)
        run_as = ["runuser", "-u", "postgres", "--"]
    port = _free_port()
    env = {**os.environ, "LC_ALL": "C"}
    subprocess.run([*run_as, str(bindir / "initdb"), "-D", str(data / "db"), "-U", "postgres",
                    "--auth=trust", "-E", "UTF8"], check=True, capture_output=True, env=env,
                   timeout=120)
    subprocess.run([*run_as, str(bindir / "pg_ctl"), "-D", str(data / "db"), "-l",
                    str(data / "log"), "-w", "-t", "60", "-o",
                    f"-h 127.0.0.1 -p {port} -k {data}", "start"],
                   check=True, capture_output=True, env=env, timeout=120)
    try:
        yield f"postgresql://postgres@127.0.0.1:{port}/postgres"
    finally:
        subprocess.run([*run_as, str(bindir / "pg_ctl"), "-D", str(data / "db"), "-m", "fast",
                        "-w", "stop"], capture_output=True, env=env, timeout=120)
        shutil.rmtree(data, ignore_errors=True)


def test_study_on_a_postgresql_server(postgres, tmp_path):
    space = _space(tmp_path)
    res = tune("reservoir", trials=2, storage=postgres, study="pg", space=space,
               out=tmp_path, executor=SerialExecutor(), progress=False)
    assert res.complete + res.pruned == 2 and "postgresql://postgres@127.0.0.1" in res.storage
    res = tune("reservoir", trials=3, storage=postgres, study="pg", space=space,
               out=tmp_path, executor=SerialExecutor(), progress=False)
    assert res.ran == 1 and _finished(postgres, "pg") == 3
    assert "pg" in res.best_config.read_text().splitlines()[0]


# ------------------------------------------------------------------------ Ray
@pytest.fixture(scope="module")
def ray_cluster():
    """One local Ray cluster (2 CPUs, 127.0.0.1) for the module; yields its address."""
    import ray
    for attempt in range(3):   # Ray gives its raylet 30 s to register: a loaded machine retries
        try:
            ray.init(num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1",
                     log_to_driver=False, configure_logging=False)
            break
        except Exception:
            ray.shutdown()
            if attempt == 2:
                raise
    try:
        yield ray.get_runtime_context().gcs_address
    finally:
        ray.shutdown()


def _tune_cmd(address: str, space: Path, out: Path, trials: int, *extra: str) -> list[str]:
    return [sys.executable, "-m", "torchrc.cli", "tune", "--address", address, "--space",
            str(space), "--out", str(out), "--trials", str(trials), "--no-progress", *extra]


def _env():
    return {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}


def _trial_workers() -> list[int]:
    """PIDs of Ray worker processes running a trial right now (their title is ray::run_trial)."""
    pids = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                if (p / "cmdline").read_bytes().startswith(b"ray::run_trial"):
                    pids.append(int(p.name))
            except OSError:
                pass
    return pids


def test_a_killed_worker_does_not_lose_the_study(ray_cluster, tmp_path):
    from torchrc.distributed.executor import RayExecutor

    killed: list[int] = []

    def killer():   # kill the first worker seen running a trial in two polls 0.2 s apart
        deadline = time.monotonic() + 240     # (a trial here takes ~1.3 s when the machine is
        last: set[int] = set()                # idle; a longer wait missed every trial once,
        while not killed and time.monotonic() < deadline:   # in a loaded CI run)
            pids = _trial_workers()
            both = [p for p in pids if p in last]
            if both:
                os.kill(both[0], signal.SIGKILL)
                killed.append(both[0])
            last = set(pids)
            time.sleep(0.2)

    thread = threading.Thread(target=killer, daemon=True)
    thread.start()
    db = tmp_path / "optuna.db"
    res = tune("reservoir", trials=4, space=_space(tmp_path, fixed={
        **TINY["fixed"], "trainer.max_epochs": 4}), out=tmp_path,
        executor=RayExecutor(address=ray_cluster), progress=False)
    thread.join(timeout=5)
    assert killed, "no trial worker was seen to kill"
    url = f"sqlite:///{db.resolve()}"
    states = _states(url, "reservoir-asimo")
    # the study completed: the killed trial was re-run by Ray (or recorded as failed)
    assert _finished(url, "reservoir-asimo") == 4 and "RUNNING" not in states
    assert res.complete + res.pruned == 4
    with sqlite3.connect(db) as con:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"


def test_interrupted_study_resumes_and_two_processes_share_one(ray_cluster, tmp_path):
    space = _space(tmp_path)
    out = tmp_path / "t"
    url = f"sqlite:///{(out / 'optuna.db').resolve()}"
    # 1. a 4-trial study interrupted (Ctrl-C) after its first finished trial
    proc = subprocess.Popen(_tune_cmd(ray_cluster, space, out, 4), cwd=REPO,
                            env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 900   # a fresh driver's workers import torch first: slow
    while time.monotonic() < deadline and proc.poll() is None:   # on a loaded machine
        if (out / "optuna.db").exists():
            try:
                if _finished(url, "reservoir-asimo") >= 1:
                    break
            except Exception:   # the study is being created
                pass
        time.sleep(0.5)
    assert proc.poll() is None, proc.stdout.read().decode()[-2000:]
    proc.send_signal(signal.SIGINT)
    text = proc.communicate(timeout=120)[0].decode()
    assert proc.returncode == 130, text[-2000:]
    assert "rerun the same command to continue" in text
    states = _states(url, "reservoir-asimo")
    done = _finished(url, "reservoir-asimo")
    assert 1 <= done < 4 and "RUNNING" not in states, states
    kept = [(t.number, t.params, t.value) for t in
            optuna.load_study(study_name="reservoir-asimo", storage=url).trials
            if t.state.name == "COMPLETE"]
    # 2. resumed (here, on this process's warm Ray workers): the study reaches 4, the finished
    # trials unchanged
    from torchrc.distributed.executor import RayExecutor

    res = tune("reservoir", trials=4, space=space, out=out,
               executor=RayExecutor(address=ray_cluster), progress=False)
    assert res.ran == 4 - done and _finished(url, "reservoir-asimo") == 4
    study = optuna.load_study(study_name="reservoir-asimo", storage=url)
    assert [(t.number, t.params, t.value) for t in study.trials
            if t.number in {k[0] for k in kept}] == kept
    assert (out / "reservoir-asimo.yaml").is_file()
    # 3. two tune processes on one study, started together: both contribute
    cmds = [_tune_cmd(ray_cluster, space, out, 6, "--study", "shared") for _ in range(2)]
    procs = [subprocess.Popen(c, cwd=REPO, env=_env(), stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT) for c in cmds]
    outs = [p.communicate(timeout=600)[0].decode() for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    shared = optuna.load_study(study_name="shared", storage=url)
    finished = [t for t in shared.trials if t.state.name in ("COMPLETE", "PRUNED")]
    assert len(finished) >= 6
    assert len({t.user_attrs["driver"] for t in finished}) == 2, \
        [t.user_attrs["driver"] for t in finished]


def test_reproduce_quick_through_ray_equals_the_serial_run(ray_cluster, tmp_path):
    from torchrc.distributed.executor import RayExecutor
    from torchrc.paper.reproduce import reproduce

    kw = dict(models=["reservoir", "mlp"], seeds=2, quick=True, progress=False,
              echo=lambda *a: None, hybrid=False)
    serial = reproduce(tmp_path / "serial", **kw)
    with RayExecutor(address=ray_cluster) as ex:
        par = reproduce(tmp_path / "ray", executor=ex, **kw)
    a, b = tmp_path / "serial", tmp_path / "ray"
    assert (a / "rows.csv").read_bytes() == (b / "rows.csv").read_bytes()
    assert serial["rows"] == par["rows"]
    for name in ("reservoir-seed0", "reservoir-seed1", "mlp-seed0", "mlp-seed1"):
        wa = torch.load(a / "checkpoints" / f"{name}.ckpt", weights_only=False)["state_dict"]
        wb = torch.load(b / "checkpoints" / f"{name}.ckpt", weights_only=False)["state_dict"]
        assert wa.keys() == wb.keys() and all(torch.equal(wa[k], wb[k]) for k in wa)
    assert list((b / "tb" / "mlp" / "seed1").glob("events.out.tfevents.*"))

    def report(p):   # the report, less what is measured time: the date, wall time, and the
        # tables' last column ("train time / seed [s]")
        lines = [ln for ln in (p / "report.md").read_text().splitlines()
                 if not ln.startswith(("- date:", "- total wall time:"))]
        return [ln.rstrip("|").rsplit("|", 1)[0] if ln.startswith("|") else ln for ln in lines]

    assert report(a) == report(b)


def test_a_trial_prunes_by_its_spaces_pruner_not_optunas_default():
    """The worker's study carries the space's pruner: with a warm-up beyond the reported step a
    trial far worse than every earlier one is not pruned (Optuna's default median rule, what a
    plain ``load_study`` gives, prunes it), and with the default settings it is."""
    from types import SimpleNamespace

    from torchrc.distributed.objective import trial_study

    storage = optuna.storages.InMemoryStorage()
    study = optuna.create_study(study_name="s", storage=storage)
    for _ in range(6):
        t = study.ask()
        t.report(1.0, 0)
        study.tell(t, 1.0)
    worse = study.ask()
    worse.report(10.0, 0)
    assert optuna.trial.Trial(optuna.load_study(study_name="s", storage=storage),
                              worse._trial_id).should_prune()
    for pruner, prunes in (({"n_warmup_steps": 1000}, False), ({}, True),
                           ({"n_startup_trials": 10}, False)):
        job = SimpleNamespace(study="s", space=SimpleNamespace(pruner=pruner))
        assert bool(optuna.trial.Trial(trial_study(job, storage),
                                       worse._trial_id).should_prune()) is prunes, pruner
