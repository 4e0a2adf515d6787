"""The ``extrapolate`` tuning objective: outer caps of the training pattern (spatial) next to the
leave-one-offset-out fold (tool); inside the training data, never a test sweep."""

from __future__ import annotations

import pytest
import torch
import yaml

from torchrc.distributed import holdout
from torchrc.distributed.holdout import CAPS, Objective, cap_mask, free_run_score
from torchrc.distributed.space import load_space
from torchrc.errors import SearchSpaceError


@pytest.fixture(scope="module")
def paper_set():
    from torchrc.data import training_set

    ts = training_set()
    return ts, list(ts.names), ts.segment_length


def _splits(paper_set, spec):
    ts, names, n = paper_set
    return Objective.parse(spec).splits(names, n, ts.offsets[::n], ts.targets)


def _rows(targets: torch.Tensor, offsets: torch.Tensor) -> set[tuple[int, ...]]:
    """Samples as integer nanometres (12 numbers: targets and offsets of both hands)."""
    x = torch.cat([targets.reshape(-1, 6), offsets.reshape(-1, 6)], dim=1)
    return {tuple(r) for r in (x * 1e9).round().to(torch.int64).tolist()}


def test_caps_hold_out_samples_beyond_the_training_part_along_their_direction(paper_set):
    ts, names, n = paper_set
    splits = _splits(paper_set, "extrapolate")
    assert [s.name for s in splits] == [f"cap-{c}" for c in CAPS] + ["default"]
    assert sum(s.weight for s in splits) == pytest.approx(1.0)
    assert sum(s.weight for s in splits if s.name.startswith("cap-")) == pytest.approx(0.5)
    right = ts.targets[:, 1]
    for sp, direction in zip(splits, CAPS):
        held = torch.zeros(len(ts), dtype=torch.bool)
        for a, b in sp.chunks:
            assert 0 <= a < b <= len(ts) and a // n == (b - 1) // n   # inside one segment
            held[a:b] = True
        assert torch.equal(held, cap_mask(ts.targets, n, direction))
        assert sorted(sp.train.tolist() + torch.nonzero(held).reshape(-1).tolist()) \
            == list(range(len(ts)))                                   # a partition
        axis, sign = {"up": (2, 1), "down": (2, -1), "out": (1, -1), "in": (1, 1)}[direction]
        for k in range(len(names)):                 # (right centre at y < 0: out is -y)
            seg = torch.arange(k * n, (k + 1) * n)
            coord = sign * right[seg, axis]
            train = coord[~held[seg]]
            out = coord[held[seg]]
            # every held-out target lies beyond every training target of its segment
            assert out.numel() > 0 and float(out.min()) > float(train.max())
            r = float(torch.linalg.vector_norm(right[seg] - right[seg].mean(0), dim=-1).max())
            assert float(out.max()) - float(train.max()) > 0.1 * r  # a real step outward
    # the tool fold is offset-out's
    [tool] = Objective.parse("offset-out").splits(names, n, ts.offsets[::n])
    assert splits[-1].train.tolist() == tool.train.tolist() and splits[-1].chunks == tool.chunks


def test_no_fold_contains_a_test_sweep_sample(paper_set):
    from torchrc.data import Placement
    from torchrc.eval.sweeps import all_cases, heldout_cases, test_cases

    ts, _, _ = paper_set
    ws = Placement()
    sweeps = set()
    for case in all_cases(ws=ws) + heldout_cases(ws=ws) + test_cases(ws=ws):
        if case.sweep == "train":            # the training pattern itself
            continue
        t = case.targets
        sweeps |= _rows(t, torch.as_tensor(case.offsets, dtype=torch.float64).expand_as(t))
    training = _rows(ts.targets, ts.offsets)
    assert len(training) > 0.9 * len(ts)
    for sp in _splits(paper_set, "extrapolate;cap=0.6"):
        held = torch.cat([torch.arange(a, b) for a, b in sp.chunks])
        for idx in (sp.train, held):
            rows = _rows(ts.targets[idx], ts.offsets[idx])
            assert rows <= training and not rows & sweeps, sp.name


@pytest.mark.parametrize("spec, message", [
    ({"kind": "extrapolate", "capz": ["up"]}, "unknown option(s) ['capz']"),
    ({"kind": "extrapolate", "caps": ["upward"]}, "unknown cap directions ['upward']"),
    ({"kind": "extrapolate", "caps": "up"}, "caps must be a list"),
    ({"kind": "extrapolate", "caps": ["up", "up"]}, "cap directions repeat"),
    ({"kind": "extrapolate", "cap": 1.5}, "cap must be a number in (0, 1)"),
    ({"kind": "extrapolate", "cap": "high"}, "cap must be a number in (0, 1)"),
    ({"kind": "offset-out", "caps": ["up"]}, "takes no caps"),
    ("extrapolate;capz=0.5", "unknown option 'capz=0.5'"),
    ("extrapolate;cap=x", "cap must be a number"),
    ("extrapolate;tool_weight=1", "tool_weight must be a number in [0, 1)"),
    ("extrapolate:default;tool_weight=0", "name no folds"),
    ("extrapolate;free_run=-0.1", "free_run must be a finite number >= 0"),
    ("extrapolate;free_run=inf", "free_run must be a finite number >= 0"),
    ("holdout;free_run=x", "free_run must be a number"),
    ({"kind": "extrapolate", "free_run": "high"}, "free_run must be a finite number >= 0"),
    ({"kind": "extrapolate", "free_run": True}, "free_run must be a finite number >= 0"),
])
def test_a_bad_extrapolate_option_is_one_clear_error(tmp_path, spec, message):
    space = {"seeds": [0], "objective": spec,
             "params": {"model.init_args.input_gain": {"type": "float", "low": 0.05, "high": 0.2}}}
    path = tmp_path / "space.yaml"
    path.write_text(yaml.safe_dump(space))
    with pytest.raises(SearchSpaceError) as err:
        load_space("reservoir", path)
    assert message in str(err.value), str(err.value)
    assert "objective" in str(err.value)


def test_a_cap_that_holds_out_nothing_is_refused(paper_set):
    ts, names, n = paper_set
    # a right target moving along y only: the up cap is empty
    targets = torch.zeros(2 * 8, 2, 3, dtype=torch.float64)
    targets[:, 1, 1] = torch.tensor([-0.3, -0.2] * 8)
    with pytest.raises(SearchSpaceError, match="up cap beyond 0.8 x radius holds out 0 of 16"):
        Objective.parse("extrapolate:a").splits(["a", "b"], 8, None, targets)
    with pytest.raises(SearchSpaceError, match="needs the training set's targets"):
        Objective.parse("extrapolate").splits(names, n, ts.offsets[::n])
    with pytest.raises(SearchSpaceError, match="moving right target"):
        Objective.parse("extrapolate:a").splits(["a", "b"], 8, None, torch.zeros(16, 2, 3))


@pytest.mark.parametrize("spec", ["extrapolate", "extrapolate:x-off;caps=up,out;cap=0.7",
                                  "extrapolate;caps=in;tool_weight=0.25",
                                  "extrapolate;free_run=0.1", "holdout;free_run=0.25",
                                  "offset-out:default", "holdout"])
def test_an_objective_survives_its_text_form(spec):
    obj = Objective.parse(spec)
    assert str(obj) == spec and Objective.parse(str(obj)) == obj
    assert Objective.parse({"kind": "extrapolate", "caps": ["up", "out"], "cap": 0.7,
                            "folds": ["x-off"]}) == Objective.parse(
        "extrapolate:x-off;caps=up,out;cap=0.7")


def test_a_trial_value_weighs_the_caps_and_the_tool_folds_equally(monkeypatch, paper_set):
    """run_trial's value with a stand-in model whose held-out score is known per split."""
    from torchrc.distributed import objective
    from torchrc.distributed.space import SearchSpace

    scores = {"cap-up": 1.0, "cap-out": 3.0, "default": 10.0}

    class Fake:
        def __init__(self, split):
            self.split = split

        def score(self, model):
            return scores[self.split.name]

    class Trainer:
        callbacks: list = []

        def fit(self, model, datamodule):
            pass

    monkeypatch.setattr(objective, "build_trial",
                        lambda space, values, robot, seed, split: (None, Fake(split), Trainer()))
    space = SearchSpace(config="reservoir", params={}, seeds=(0, 1),
                        objective=Objective.parse("extrapolate;caps=up,out"))
    res = objective.run_trial(objective.TrialJob(space, {}, "asimo"))
    assert res["state"] == "complete" and res["splits"] == ["cap-up", "cap-out", "default"]
    assert res["value"] == pytest.approx(0.5 * (1.0 + 3.0) / 2 + 0.5 * 10.0)
    space.objective = Objective.parse("extrapolate;caps=up,out;tool_weight=0.25")
    res = objective.run_trial(objective.TrialJob(space, {}, "asimo"))
    assert res["value"] == pytest.approx(0.75 * (1.0 + 3.0) / 2 + 0.25 * 10.0)
    space.objective = Objective.parse("extrapolate;caps=up,out;tool_weight=0")
    res = objective.run_trial(objective.TrialJob(space, {}, "asimo"))
    assert res["splits"] == ["cap-up", "cap-out"] and res["value"] == pytest.approx(2.0)


def test_free_run_is_checked_and_recorded():
    obj = Objective.parse({"kind": "extrapolate", "free_run": 0.1})
    assert obj.free_run == 0.1 and obj == Objective.parse("extrapolate;free_run=0.1")
    assert "worst free run" in obj.describe()
    assert Objective.parse("extrapolate").free_run == 0 and "free run" not in str(Objective())


class _Replay:
    """A stand-in network: ``predict`` returns the targets' x coordinates as "angles" and records
    the length of every call."""

    robot = None

    def __init__(self):
        self.training, self.calls = True, []

    def eval(self):
        self.training = False
        return self

    def train(self, mode=True):
        self.training = mode
        return self

    def predict(self, targets, offsets):
        self.calls.append(len(targets))
        return targets[..., 0]                       # (T, 2)


def test_free_run_score_is_the_worst_trained_segment_by_hand(monkeypatch):
    # the stand-in distance of a sample is |q| per hand, q = the targets' x: a segment's mean
    # error is the mean |x| of its targets (both hands)
    monkeypatch.setattr(holdout, "tool_tip_distances", lambda robot, q, t, o: q.abs())
    n = 4
    x = torch.tensor([1.0, 1.0, 1.0, 1.0,          # segment 0: mean 1
                      5.0, 5.0, 5.0, 5.0,          # segment 1: mean 5
                      2.0, -4.0, 2.0, 4.0])        # segment 2: mean (2 + 4 + 2 + 4) / 4 = 3
    u = torch.zeros(3 * n, 12, dtype=torch.float64)
    u[:, 6] = x                                    # left target x
    u[:, 9] = x                                    # right target x
    model = _Replay()
    assert free_run_score(model, u, n, torch.tensor([1, 2, 8])) == pytest.approx(3.0)
    assert model.calls == [n, n] and model.training        # whole segments, mode restored
    assert free_run_score(model, u, n, torch.tensor([0, 5])) == pytest.approx(5.0)
    u[9, 9] = float("nan")
    assert free_run_score(model, u, n, torch.tensor([8])) == float("inf")
    with pytest.raises(ValueError, match="tiling u"):
        free_run_score(model, u[:-1], n, torch.tensor([0]))


def test_a_trial_value_adds_the_weighted_worst_free_run(monkeypatch):
    """value = weighted mean of the held-out scores + free_run x the largest free run over every
    (seed, split) network."""
    from torchrc.distributed import objective
    from torchrc.distributed.space import SearchSpace

    scores = {"cap-up": 1.0, "cap-out": 3.0, "default": 10.0}
    free = {(0, "cap-up"): 2.0, (0, "cap-out"): 4.0, (0, "default"): 3.0,
            (1, "cap-up"): 40.0, (1, "cap-out"): 5.0, (1, "default"): 6.0}

    class Fake:
        def __init__(self, seed, split):
            self.seed, self.split = seed, split

        def score(self, model):
            return scores[self.split.name]

        def free_run_score(self, model):
            return free[(self.seed, self.split.name)]

    class Trainer:
        callbacks: list = []

        def fit(self, model, datamodule):
            pass

    monkeypatch.setattr(objective, "build_trial",
                        lambda space, values, robot, seed, split: (None, Fake(seed, split),
                                                                   Trainer()))
    space = SearchSpace(config="reservoir", params={}, seeds=(0, 1),
                        objective=Objective.parse("extrapolate;caps=up,out;free_run=0.1"))
    res = objective.run_trial(objective.TrialJob(space, {}, "asimo"))
    assert res["state"] == "complete"
    assert res["free_run"] == [2.0, 4.0, 3.0, 40.0, 5.0, 6.0]
    assert res["value"] == pytest.approx(0.5 * (1.0 + 3.0) / 2 + 0.5 * 10.0 + 0.1 * 40.0)
    free[(1, "cap-up")] = float("nan")
    res = objective.run_trial(objective.TrialJob(space, {}, "asimo"))
    assert res["state"] == "fail" and "free run on split cap-up" in res["message"]
    space.objective = Objective.parse("extrapolate;caps=up,out")   # off: never computed
    res = objective.run_trial(objective.TrialJob(space, {}, "asimo"))
    assert res["free_run"] == [] and res["value"] == pytest.approx(0.5 * 2.0 + 0.5 * 10.0)


def test_the_largest_tool_fold_by_hand():
    """``tool_fold=largest`` leaves out the offset with the longest right tool (hand-computed
    lengths: a 3 cm, b 5 cm = |(3, 4, 0)|, c 4 cm), and only that offset's whole segment."""
    from torchrc.distributed.holdout import largest_fold

    offsets = torch.zeros(3, 2, 3, dtype=torch.float64)
    offsets[:, 0] = torch.tensor([0.09, 0.0, 0.0], dtype=torch.float64)  # left: not swept
    offsets[0, 1] = torch.tensor([0.03, 0.0, 0.0], dtype=torch.float64)
    offsets[1, 1] = torch.tensor([0.03, 0.04, 0.0], dtype=torch.float64)
    offsets[2, 1] = torch.tensor([0.0, 0.0, -0.04], dtype=torch.float64)
    assert largest_fold(["a", "b", "c"], offsets) == ["b"]
    [split] = Objective.parse("offset-out;tool_fold=largest").splits(["a", "b", "c"], 4, offsets)
    assert split.name == "b" and split.chunks == ((4, 8),)
    assert split.train.tolist() == [0, 1, 2, 3, 8, 9, 10, 11]
    offsets[2, 1] = torch.tensor([0.0, 0.0, 0.05], dtype=torch.float64)  # a tie
    with pytest.raises(SearchSpaceError, match=r"\['b', 'c'\] share the longest right tool"):
        largest_fold(["a", "b", "c"], offsets)


def test_the_largest_tool_fold_of_the_paper_set_is_x_off(paper_set):
    ts, names, n = paper_set
    splits = _splits(paper_set, "extrapolate;tool_fold=largest")
    assert [s.name for s in splits] == [f"cap-{c}" for c in CAPS] + ["x-off"]
    assert [s.weight for s in splits] == pytest.approx([0.125] * 4 + [0.5])
    j = names.index("x-off")
    assert splits[-1].chunks == ((j * n, (j + 1) * n),)
    assert splits[-1].train.tolist() == [i for i in range(len(ts)) if i // n != j]
    # the caps are the default objective's, unchanged; the default fold is the spanning one
    default = _splits(paper_set, "extrapolate")
    assert [(s.name, s.train.tolist(), s.chunks) for s in splits[:4]] \
        == [(s.name, s.train.tolist(), s.chunks) for s in default[:4]]
    assert default[-1].name == "default" and Objective().tool_fold == "spanning"


@pytest.mark.parametrize("spec, message", [
    ("extrapolate;tool_fold=biggest", "unknown tool_fold 'biggest' (known: ['spanning', 'largest'])"),
    ({"kind": "extrapolate", "tool_fold": 3}, "unknown tool_fold 3"),
    ("extrapolate:default;tool_fold=largest", "picks the fold itself; name no folds"),
    ("extrapolate;tool_weight=0;tool_fold=largest", "tool_fold=largest needs tool folds"),
    ("holdout;tool_fold=largest", "tool_fold=largest needs tool folds"),
    ("extrapolate;tool_fold", "unknown option 'tool_fold'"),
])
def test_a_bad_tool_fold_is_one_clear_error(tmp_path, spec, message):
    test_a_bad_extrapolate_option_is_one_clear_error(tmp_path, spec, message)


@pytest.mark.parametrize("spec", ["extrapolate;tool_fold=largest;free_run=0.1",
                                  "offset-out;tool_fold=largest"])
def test_a_tool_fold_survives_its_text_form(spec):
    obj = Objective.parse(spec)
    assert str(obj) == spec and Objective.parse(str(obj)) == obj
    assert obj == Objective.parse({"kind": spec.split(";")[0], "tool_fold": "largest",
                                   "free_run": obj.free_run})
    assert "longest training tool" in obj.describe()
    assert "tool_fold" not in str(Objective.parse("extrapolate;tool_fold=spanning"))


def test_the_default_tool_fold_keeps_every_study_digest():
    from torchrc.distributed.space import SearchSpace

    def digest(objective):
        return SearchSpace(config="reservoir", params={}, seeds=(0, 1),
                           objective=Objective.parse(objective)).digest()

    assert digest("extrapolate") == digest("extrapolate;tool_fold=spanning")
    assert digest("extrapolate") != digest("extrapolate;tool_fold=largest")
    # the digest the shipped presets' headers record for the packaged preset space
    from importlib.resources import files

    space = files("torchrc") / "configs" / "search" / "presets" / "reservoir.yaml"
    header = (files("torchrc") / "configs" / "presets" / "g1" / "reservoir.yaml").read_text()
    recorded = header.split("(digest ")[1].split(")")[0]
    assert load_space("reservoir", str(space)).digest() == recorded


def test_rank_objective_counts_concordant_pairs_per_robot_by_hand():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "rank_objective.py"
    spec = importlib.util.spec_from_file_location("rank_objective", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    # robot a: values 1, 2, 3 against sweeps 1, 3, 2 -> pairs (1,2) yes, (1,3) yes, (2,3) no;
    # robot b: 5, 4 against 1, 2 -> no; cross-robot pairs are not counted
    entries = [{"robot": "a", "v": 1, "s": 1}, {"robot": "a", "v": 2, "s": 3},
               {"robot": "b", "v": 5, "s": 1}, {"robot": "a", "v": 3, "s": 2},
               {"robot": "b", "v": 4, "s": 2}]
    assert mod.concordance(entries, "v", "s") == {"a": (2, 3), "b": (0, 1)}
