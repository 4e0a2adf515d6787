"""Search spaces: which config values ``torchrc tune`` varies, declared in YAML next to the configs.

``torchrc/configs/search/<config>.yaml`` (or any file passed as ``--space``)::

    seeds: [0]                      # networks trained per trial; the score is their mean
    fixed:                          # set in every trial (optional)
      trainer.max_epochs: 15
    params:                         # varied: a dotted path into the config -> a distribution
      model.init_args.input_gain: {type: float, low: 0.03, high: 0.3, log: true}
      model.init_args.bpdc_lr.1:  {type: float, low: 0.003, high: 0.1, log: true}   # list item 1
      model.init_args.n_reservoir: {type: int, low: 200, high: 800, step: 100}
      model.init_args.activation: {type: categorical, choices: [tanh, silu]}
    objective: holdout              # or offset-out / extrapolate / {kind: offset-out, folds: [x-off]}
    sampler: {n_startup_trials: 8}  # Optuna TPE options (optional)
    pruner: {n_startup_trials: 4, n_warmup_steps: 3}   # Optuna median pruner (optional)

A path names a key of the config (``model.init_args.X``, ``data.init_args.X``, ``trainer.X``); a
numeric part indexes a list (``bpdc_lr.1`` is the end rate of the ``(start, end)`` schedule). A
key that is not in the config must be a parameter of the configured class (or of
``lightning.Trainer``): anything else is a ``SearchSpaceError`` naming it.
``objective`` is the validation scheme (``Objective``: the
default ``holdout`` interpolates inside the training pattern, ``offset-out`` leaves each training
tool out in turn and predicts it, ``extrapolate`` also holds out the training pattern's outer caps;
``;free_run=W`` after any of them adds W x the worst free run of a whole training segment, a
stability term; ``;tool_fold=largest`` after offset-out or extrapolate leaves the longest training
tool out instead of the direction-keeping one).
"""

from __future__ import annotations

import copy
import hashlib
import importlib
import inspect
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from torchrc.distributed.holdout import Objective
from torchrc.errors import SearchSpaceError
from torchrc.training import CONFIG_DIR, config_path, known_configs

__all__ = ["SPACE_DIR", "Param", "SearchSpace", "config_file", "load_space", "space_path",
           "set_path", "get_path"]

#: the packaged search spaces, one per config
SPACE_DIR = CONFIG_DIR / "search"

_TYPES = {"float": {"low", "high", "log", "step"}, "int": {"low", "high", "log", "step"},
          "categorical": {"choices"}}
_TOP = {"seeds", "fixed", "params", "sampler", "pruner", "objective"}
_SAMPLER = {"n_startup_trials", "seed", "multivariate"}
_PRUNER = {"n_startup_trials", "n_warmup_steps", "interval_steps"}


@dataclass(frozen=True)
class Param:
    """One varied value: ``type`` float / int (``low``..``high``, ``log``, ``step``) or
    categorical (``choices``)."""

    path: str
    type: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    step: float | None = None
    choices: tuple = ()
    encoded: bool = False   # choices that are lists/mappings are offered to Optuna as JSON text

    def decode(self, value: Any) -> Any:
        """A sampled value as the config value (JSON-encoded choices parsed back).

        Parameters
        ----------
        value : Any
            What Optuna sampled.

        Returns
        -------
        Any
        """
        return json.loads(value) if self.encoded else value

    def distribution(self) -> Any:
        """The Optuna distribution of this value (``FloatDistribution``, ``IntDistribution`` or
        ``CategoricalDistribution``)."""
        from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution

        if self.type == "float":
            return FloatDistribution(self.low, self.high, log=self.log, step=self.step)
        if self.type == "int":
            return IntDistribution(int(self.low), int(self.high), log=self.log,
                                   step=int(self.step or 1))
        return CategoricalDistribution(self.choices)


@dataclass
class SearchSpace:
    """A parsed, checked search space over the config ``config`` (a name or YAML path)."""

    config: str
    params: dict[str, Param]
    fixed: dict[str, Any] = field(default_factory=dict)
    seeds: tuple[int, ...] = (0,)
    sampler: dict = field(default_factory=dict)
    pruner: dict = field(default_factory=dict)
    source: str = ""
    objective: Objective = field(default_factory=Objective)
    base: dict | None = None   # the config as read when the space was loaded (travels to workers)

    def distributions(self) -> dict:
        """{path: optuna distribution} for ``study.ask(...)``."""
        return {k: p.distribution() for k, p in self.params.items()}

    def decode(self, values: dict[str, Any]) -> dict[str, Any]:
        """Sampled values as config values.

        Parameters
        ----------
        values : dict
            ``trial.params`` ({path: sampled value}).

        Returns
        -------
        dict
            {path: config value}.
        """
        return {k: self.params[k].decode(v) if k in self.params else v for k, v in values.items()}

    def base_config(self) -> dict:
        """The config's YAML as a dict (a fresh copy; read when the space was loaded, so a worker
        on another machine needs no copy of the file)."""
        if self.base is not None:
            return copy.deepcopy(self.base)
        return yaml.safe_load(config_file(self.config).read_text())

    def apply(self, values: dict[str, Any], robot: str | None = None) -> dict:
        """The trial's config.

        Parameters
        ----------
        values : dict
            ``trial.params``; set after ``fixed``.
        robot : str, optional
            Set for the model and the data where their classes take a robot.

        Returns
        -------
        dict
            A fresh copy of the config with the values set.
        """
        cfg = self.base_config()
        for path, value in {**self.fixed, **self.decode(values)}.items():
            set_path(cfg, path, value)
        if robot is not None:
            for part in ("model", "data"):
                if "robot" in _class_params(cfg, part):
                    set_path(cfg, f"{part}.init_args.robot", robot)
        return cfg

    def default_values(self) -> dict[str, Any]:
        """The config's own values of the varied paths, as Optuna parameters (for
        ``study.enqueue_trial``: the shipped default as a study's first trial).

        Raises
        ------
        SearchSpaceError
            A varied path the config does not set, or a default outside its range / choices.
        """
        cfg = self.base_config()
        for path, value in self.fixed.items():
            set_path(cfg, path, value)
        out = {}
        for path, p in self.params.items():
            try:
                value = get_path(cfg, path)
            except (KeyError, IndexError, TypeError):
                raise SearchSpaceError(f"{self.source}: '{path}' is not set in config "
                                       f"'{self.config}', so its default cannot be enqueued") from None
            if p.type == "categorical":
                value = json.dumps(value) if p.encoded else value
                ok = value in p.choices
            else:
                ok = p.low <= value <= p.high
            if not ok:
                raise SearchSpaceError(f"{self.source}: the default {path}={value!r} of "
                                       f"'{self.config}' is outside the searched range")
            out[path] = value
        return out

    def digest(self) -> str:
        """A short hash of what the space varies and fixes (recorded in the study)."""
        spec = {"params": {k: vars(p) for k, p in sorted(self.params.items())},
                "fixed": self.fixed, "seeds": list(self.seeds)}
        if self.objective != Objective():   # studies of the default objective keep their digest
            spec["objective"] = str(self.objective)
        return hashlib.sha256(json.dumps(spec, sort_keys=True, default=str).encode()).hexdigest()[:12]


def config_file(config: str) -> Path:
    """The file of a config.

    Parameters
    ----------
    config : str
        A packaged Lightning config name (``torchrc.training.config_path``), a packaged
        echo-state task (``torchrc/configs/rc/<name>.yaml``, ``torchrc.distributed.rc_task``)
        or a YAML path.

    Returns
    -------
    Path

    Raises
    ------
    KeyError
        An unknown name (naming the known ones).
    FileNotFoundError
        A YAML path that does not exist.
    """
    from torchrc.distributed.rc_task import RC_CONFIG_DIR

    rc = RC_CONFIG_DIR / f"{config}.yaml"
    if "/" not in str(config) and rc.is_file():
        return rc
    try:
        return config_path(config)
    except KeyError:
        tasks = sorted(p.stem for p in RC_CONFIG_DIR.glob("*.yaml"))
        raise KeyError(f"unknown config '{config}'; packaged configs are "
                       f"{known_configs()}"
                       f", echo-state tasks {tasks} (or pass a path to a .yaml file)") from None


def space_path(config: str) -> Path:
    """The packaged search space of a config.

    Parameters
    ----------
    config : str
        A config name or path (its stem names the space).

    Returns
    -------
    Path
        ``SPACE_DIR/<name>.yaml``.

    Raises
    ------
    SearchSpaceError
        No space ships for it.
    """
    p = SPACE_DIR / f"{Path(str(config)).stem}.yaml"
    if not p.is_file():
        known = sorted(q.stem for q in SPACE_DIR.glob("*.yaml"))
        raise SearchSpaceError(f"no search space for config '{config}'; packaged spaces are "
                               f"{known} (or pass --space FILE)")
    return p


def _parts(path: str) -> list:
    return [int(p) if p.isdigit() else p for p in path.split(".")]


def get_path(cfg: dict, path: str) -> Any:
    """The value at a dotted path.

    Parameters
    ----------
    cfg : dict
        A parsed config.
    path : str
        ``a.b.c``; numeric parts index lists.

    Returns
    -------
    Any
        ``cfg[a][b][c]``.

    Raises
    ------
    KeyError, IndexError, TypeError
        The path is not in ``cfg``.
    """
    node: Any = cfg
    for p in _parts(path):
        node = node[p]
    return node


def set_path(cfg: dict, path: str, value: Any) -> None:
    """Set the value at a dotted path (missing mapping keys are created).

    Parameters
    ----------
    cfg : dict
        A parsed config, changed in place.
    path : str
        ``a.b.c``; numeric parts index lists.
    value : Any
        The new value.
    """
    parts = _parts(path)
    node = cfg
    for p in parts[:-1]:
        node = node[p] if isinstance(p, int) else node.setdefault(p, {})
    node[parts[-1]] = value


def _class_params(cfg: dict, part: str) -> set[str]:
    """Parameter names of the class configured under ``cfg[part]`` (``lightning.Trainer`` for
    ``trainer``)."""
    if part == "trainer":
        import lightning as L

        return set(inspect.signature(L.Trainer.__init__).parameters) - {"self"}
    try:
        mod, _, cls = cfg[part]["class_path"].rpartition(".")
        klass = getattr(importlib.import_module(mod), cls)
    except (KeyError, TypeError, ImportError, AttributeError):
        return set()
    return set(inspect.signature(klass.__init__).parameters) - {"self"}


def _check_path(cfg: dict, path: str, where: str) -> None:
    parts = _parts(path)
    node: Any = cfg
    for i, p in enumerate(parts):
        if isinstance(p, int):
            if not isinstance(node, list) or p >= len(node):
                raise SearchSpaceError(f"{where}: '{path}': item {p} of a value that is not a list "
                                       f"with {p + 1}+ items in the config")
            node = node[p]
            continue
        if isinstance(node, dict) and p in node:
            node = node[p]
            continue
        # not in the YAML: fine if the configured class takes it (and it is the last part)
        owner = parts[0]
        is_arg = ((owner == "trainer" and i == 1) or
                  (owner in ("model", "data") and i == 2 and parts[1] == "init_args"))
        if is_arg and i == len(parts) - 1 and p in _class_params(cfg, owner):
            return
        raise SearchSpaceError(f"{where}: unknown key '{path}' (not in config "
                               f"'{cfg.get('model', {}).get('class_path', '?')}' nor a parameter "
                               "of its class)")


def _param(path: str, spec: Any, where: str) -> Param:
    if not isinstance(spec, dict) or spec.get("type") not in _TYPES:
        raise SearchSpaceError(f"{where}: '{path}' needs {{type: float|int|categorical, ...}}, "
                               f"got {spec!r}")
    kind = spec["type"]
    extra = set(spec) - _TYPES[kind] - {"type"}
    if extra:
        raise SearchSpaceError(f"{where}: '{path}': unknown option(s) {sorted(extra)} for type "
                               f"{kind} (allowed: {sorted(_TYPES[kind])})")
    if kind == "categorical":
        choices = spec.get("choices")
        if not isinstance(choices, list) or not choices:
            raise SearchSpaceError(f"{where}: '{path}': choices must be a non-empty list")
        encoded = any(isinstance(c, (list, dict)) for c in choices)
        return Param(path, kind, choices=tuple(json.dumps(c) if encoded else c for c in choices),
                     encoded=encoded)
    low, high = spec.get("low"), spec.get("high")
    num = (int, float)
    if (not isinstance(low, num) or not isinstance(high, num) or isinstance(low, bool)
            or isinstance(high, bool) or not low < high):
        raise SearchSpaceError(f"{where}: '{path}': needs numbers low < high, got low={low!r} "
                               f"high={high!r}")
    log = bool(spec.get("log", False))
    if log and low <= 0:
        raise SearchSpaceError(f"{where}: '{path}': a log range needs low > 0, got {low}")
    if kind == "int" and not (float(low).is_integer() and float(high).is_integer()):
        raise SearchSpaceError(f"{where}: '{path}': an int range needs integer bounds")
    step = spec.get("step")
    if step is not None and (not isinstance(step, num) or step <= 0 or log):
        raise SearchSpaceError(f"{where}: '{path}': step must be a positive number, without log")
    return Param(path, kind, float(low) if kind == "float" else int(low),
                 float(high) if kind == "float" else int(high), log, step)


def load_space(config: str, space: str | Path | None = None) -> SearchSpace:
    """Read and check the search space of a config.

    Parameters
    ----------
    config : str
        Config name or YAML path (``config_file``).
    space : str or Path, optional
        The space's YAML (default: the packaged one, ``space_path``).

    Returns
    -------
    SearchSpace

    Raises
    ------
    SearchSpaceError
        A malformed file, an unknown top-level or distribution option, a path that is not in the
        config nor a parameter of its class, or a bad range.
    """
    path = Path(space) if space is not None else space_path(config)
    if not path.is_file():
        raise FileNotFoundError(f"search space not found: {path}")
    where = str(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise SearchSpaceError(f"{where}: not valid YAML ({exc})") from None
    if not isinstance(raw, dict) or not isinstance(raw.get("params"), dict) or not raw["params"]:
        raise SearchSpaceError(f"{where}: needs a non-empty 'params:' mapping")
    unknown = set(raw) - _TOP
    if unknown:
        raise SearchSpaceError(f"{where}: unknown key(s) {sorted(unknown)} (allowed: "
                               f"{sorted(_TOP)})")
    for name, allowed in (("sampler", _SAMPLER), ("pruner", _PRUNER)):
        bad = set(raw.get(name) or {}) - allowed
        if bad:
            raise SearchSpaceError(f"{where}: unknown {name} option(s) {sorted(bad)} (allowed: "
                                   f"{sorted(allowed)})")
    seeds = raw.get("seeds", [0])
    if (not isinstance(seeds, list) or not seeds
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)):
        raise SearchSpaceError(f"{where}: seeds must be a non-empty list of integers >= 0")
    fixed = raw.get("fixed") or {}
    if not isinstance(fixed, dict):
        raise SearchSpaceError(f"{where}: 'fixed:' must map paths to values")
    cfg = yaml.safe_load(config_file(config).read_text())
    for key in list(fixed) + list(raw["params"]):
        _check_path(cfg, str(key), where)
    both = set(fixed) & set(raw["params"])
    if both:
        raise SearchSpaceError(f"{where}: {sorted(both)} both fixed and varied")
    params = {str(k): _param(str(k), v, where) for k, v in raw["params"].items()}
    return SearchSpace(config=str(config), params=params, fixed=copy.deepcopy(fixed),
                       seeds=tuple(seeds), sampler=dict(raw.get("sampler") or {}),
                       pruner=dict(raw.get("pruner") or {}), source=where,
                       objective=Objective.parse(raw.get("objective"), f"{where}: objective"),
                       base=copy.deepcopy(cfg))
