"""The public API is documented: every public name has a docstring; the modules in STRICT are
also fully annotated, with numpydoc sections. ``make docs`` runs this file before building the
site, so a public name without a docstring fails the docs build.

"Public" is what the packages export: ``torchrc.__all__`` and the ``__all__`` of every subpackage
of ``torchrc``, with the public methods and properties of the classes among them.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import torchrc

#: Public names documented elsewhere this round (their modules are being rewritten); remove an
#: entry when its docstring lands. A name not listed here must have a docstring.
PENDING = {
}

#: Modules whose public functions and methods are fully annotated (every parameter and the
#: return) and whose docstrings have numpydoc ``Parameters`` sections where there are parameters.
STRICT = [
    "torchrc.errors",
    "torchrc.types",
    "torchrc.compat.torch",
    "torchrc.compat.lightning",
    "torchrc.data.inputs",
    "torchrc.data.offsets",
    "torchrc.data.patterns",
    "torchrc.devices",
    "torchrc.eval.timing",
    "torchrc.models.base",
    "torchrc.models.checkpoint",
    "torchrc.models.protocol",
    "torchrc.models.registry",
    "torchrc.models.reservoir_ik",
    "torchrc.robot.control",
    "torchrc.robot.control_loop",
    "torchrc.robot.load",
    "torchrc.robot.errors",
    "torchrc.robot.metrics",
    "torchrc.robot.settings",
    "torchrc.robot.tree",
    # i20 (session 3)
    "torchrc.atomic",
    "torchrc.babbling.data",
    "torchrc.babbling.goals",
    "torchrc.babbling.home",
    "torchrc.babbling.mlp_learner",
    "torchrc.babbling.module",
    "torchrc.babbling.reservoir_learner",
    "torchrc.babbling.weights",
    "torchrc.baselines.esn",
    "torchrc.baselines.mlp",
    "torchrc.baselines.rnn",
    "torchrc.cachedir",
    "torchrc.cli",
    "torchrc.data.cache",
    "torchrc.data.groundtruth",
    "torchrc.data.module",
    "torchrc.data.workspace",
    "torchrc.eval.adaptation",
    "torchrc.eval.diagnostics",
    "torchrc.eval.refinement",
    "torchrc.eval.speed",
    "torchrc.eval.summaries",
    "torchrc.eval.sweeps",
    "torchrc.graph",
    "torchrc.jit",
    "torchrc.models.ensemble",
    "torchrc.models.export",
    "torchrc.models.limits",
    "torchrc.paper.ablation",
    "torchrc.paper.figures.groundtruth",
    "torchrc.paper.figures.paper",
    "torchrc.paper.figures.postures",
    "torchrc.paper.figures.sweeps",
    "torchrc.paper.hybrid",
    "torchrc.paper.outputs",
    "torchrc.paper.report",
    "torchrc.paper.reproduce",
    "torchrc.robot.description",
    "torchrc.robot.inputs",
    "torchrc.robot.reach",
    "torchrc.robot.tasks.base",
    "torchrc.robot.tasks.gaze",
    "torchrc.robot.tasks.limits",
    "torchrc.robot.tasks.posture",
    "torchrc.robot.tasks.tool_tips",
    "torchrc.robot.urdf",
    "torchrc.threads",
    "torchrc.training",
    "torchrc.viz.animate",
    "torchrc.viz.app",
    "torchrc.viz.camera",
    "torchrc.viz.commands",
    "torchrc.viz.motions",
    "torchrc.viz.scene",
    "torchrc.viz.solvers",
    "torchrc.wizard",
    # i22 (session 3)
    "torchrc.distributed.cli",
    "torchrc.distributed.executor",
    "torchrc.distributed.extra",
    "torchrc.distributed.holdout",
    "torchrc.distributed.objective",
    "torchrc.distributed.rc_task",
    "torchrc.distributed.space",
    "torchrc.distributed.storage",
    "torchrc.distributed.study",
    # i21 (session 3)
    "torchrc.reservoir.state",
    "torchrc.readouts.base",
    "torchrc.readouts.ridge",
    "torchrc.readouts.rls",
    "torchrc.readouts.lms",
    "torchrc.readouts.online",
    "torchrc.readouts.kernels",
    "torchrc.metrics",
    "torchrc.datasets",
    "torchrc.rc.checks",
    "torchrc.rc.fit",
    "torchrc.rc.online",
    "torchrc.rc.saving",
    "torchrc.rc.export",
    "torchrc.rc.progress",
    "torchrc.rc.online_kernel",
    "torchrc.optim.schedule",
    "torchrc.reservoir.views",
    "torchrc.reservoir.config",
    "torchrc.reservoir.sparse",
    "torchrc.reservoir.vecmath",
    "torchrc.reservoir.signals",
    # i19 (session 3)
    "torchrc.robot.kinematics",
    "torchrc.hybrid.guess",
    "torchrc.hybrid.solver",
    "torchrc.hybrid.protect",
    "torchrc.hybrid.adapt",
    "torchrc.robot.native",
    "torchrc.robot.native_step",
    # i20 (session 3, part 2)
    "torchrc.datasets.chaotic",
    "torchrc.datasets.mackey_glass",
    "torchrc.datasets.mso",
    "torchrc.datasets.narma",
    "torchrc.datasets.windows",
    "torchrc.metrics.errors",
    "torchrc.metrics.memory",
    "torchrc.metrics.spectral",
    "torchrc.optim.bpdc",
    "torchrc.optim.ip",
    "torchrc.optim.applied",
    "torchrc.optim.owm",
    "torchrc.optim.rls",
    "torchrc.optim.rows",
    "torchrc.reservoir.network",
    "torchrc.reservoir.online",
    "torchrc.reservoir.connectivity",
    "torchrc.reservoir.step",
    "torchrc.reservoir.runs",
    "torchrc.reservoir.fast",
    "torchrc.reservoir.fused",
    "torchrc.reservoir.esn_fast",
    "torchrc.reservoir.native",
    "torchrc.reservoir.learn_lane",
    "torchrc.hybrid.reservoir_guess",
    "torchrc.reservoir.paper_kernel",
]


def _packages() -> list[str]:
    subs = [f"torchrc.{m.name}" for m in pkgutil.iter_modules(torchrc.__path__) if m.ispkg]
    return ["torchrc", *sorted(subs)]


def _members(obj):
    """(name, function) of a class's own public methods and property getters."""
    for name, m in vars(obj).items():
        if name.startswith("_"):
            continue
        f = m.fget if isinstance(m, property) else getattr(m, "__func__", m)
        if inspect.isfunction(f):
            yield name, f


def _public() -> dict[str, object]:
    """Qualified name (where it is defined) -> the public class, function or method."""
    out: dict[str, object] = {}
    for pkg in _packages():
        mod = importlib.import_module(pkg)
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name)
            where = getattr(obj, "__module__", None) or ""
            if inspect.ismodule(obj) or not where.startswith("torchrc") or not (
                    inspect.isclass(obj) or inspect.isfunction(obj)):  # fmt: skip
                continue  # constants, re-exported third-party names, subpackages
            qual = f"{where}.{obj.__qualname__}"
            out[qual] = obj
            if inspect.isclass(obj):
                for mname, f in _members(obj):
                    out[f"{qual}.{mname}"] = f
    return out


PUBLIC = _public()


def _has_doc(qual: str, obj) -> bool:
    """A class needs its own docstring; a method may inherit one (a framework hook it overrides)."""
    if inspect.isclass(obj):
        return bool((obj.__dict__.get("__doc__") or "").strip())
    return bool(inspect.getdoc(obj))


def test_the_walk_finds_the_api():
    assert "torchrc.robot.control.WholeBodyController.solve" in PUBLIC
    assert "torchrc.robot.load.load_robot" in PUBLIC
    assert len(PUBLIC) > 300


def test_every_public_name_has_a_docstring():
    missing = sorted(q for q, obj in PUBLIC.items() if not _has_doc(q, obj) and q not in PENDING)
    assert not missing, "public names without a docstring:\n  " + "\n  ".join(missing)


def test_pending_entries_are_still_needed():
    stale = sorted(q for q in PENDING if q in PUBLIC and _has_doc(q, PUBLIC[q]))
    assert not stale, f"documented now, remove from PENDING: {stale}"


def _overrides_framework(cls, name: str) -> bool:
    """Whether ``name`` overrides a method of a base class outside torchrc (a Lightning or torch
    hook such as ``forward`` or ``training_step``: its signature and docs are the framework's)."""
    return any(name in vars(base) for base in cls.__mro__[1:]
               if not base.__module__.startswith("torchrc") and base is not object)


def _strict_functions():
    for modname in STRICT:
        mod = importlib.import_module(modname)
        for name in mod.__all__:
            obj = getattr(mod, name)
            if getattr(obj, "__module__", None) != modname:
                continue
            if inspect.isfunction(obj):
                yield f"{modname}.{name}", obj
            elif inspect.isclass(obj):
                init = obj.__dict__.get("__init__")
                if inspect.isfunction(init) and init.__module__ == modname:
                    yield f"{modname}.{name}.__init__", init
                for mname, f in _members(obj):
                    if not _overrides_framework(obj, mname):
                        yield f"{modname}.{name}.{mname}", f


def test_strict_names_are_checked_where_they_are_defined():
    """A name a STRICT module exports is checked under its defining module (``_strict_functions``
    skips re-exports), so a STRICT package that re-exports names needs its submodules in STRICT
    too; otherwise listing the package would check nothing."""
    unchecked = []
    for modname in STRICT:
        mod = importlib.import_module(modname)
        for name in mod.__all__:
            obj = getattr(mod, name)
            where = getattr(obj, "__module__", None) or ""
            if (inspect.isfunction(obj) or inspect.isclass(obj)) and where.startswith("torchrc") \
                    and where not in STRICT:  # fmt: skip
                unchecked.append(f"{modname}.{name} (defined in {where})")
    assert not unchecked, "add the defining modules to STRICT:\n  " + "\n  ".join(unchecked)


@pytest.mark.parametrize("qual, fn", [pytest.param(q, f, id=q) for q, f in _strict_functions()])
def test_strict_modules_are_annotated_and_numpydoc(qual, fn):
    sig = inspect.signature(fn)
    params = [p for p in sig.parameters.values() if p.name not in ("self", "cls")]
    bare = [p.name for p in params if p.annotation is inspect.Parameter.empty]
    assert not bare, f"{qual}: parameters without annotation {bare}"
    assert sig.return_annotation is not inspect.Signature.empty, f"{qual}: no return annotation"
    if fn.__name__ == "__init__" or isinstance(inspect.getattr_static(fn, "fget", None), property):
        return  # documented in the class docstring
    doc = inspect.getdoc(fn) or ""
    assert doc, f"{qual}: no docstring"
    named = [p.name for p in params if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
    if named:
        assert "Parameters\n----------" in doc, f"{qual}: no numpydoc Parameters section"
        section = doc.split("Parameters\n----------", 1)[1]
        for name in named:
            assert name in section, f"{qual}: parameter {name!r} is not documented"
