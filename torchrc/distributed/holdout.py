"""The tuning objective's data: validation inside the training data, never the test sweeps.

The training set (K offsets x n samples, ``torchrc.data.training_set``; 4 x 256 for the paper)
is split into a training part and held-out chunks by one of two schemes (``Objective``):

``holdout`` (interpolation)
    the first ``n - HOLD`` samples of every offset's segment train, the last ``HOLD`` (12.5 %) are
    held out: one split.
``offset-out`` (leave one training tool out: extrapolation to an unseen tool)
    one split per held-out offset (``folds``): the other offsets' whole segments train, the
    held-out offset's whole pattern is predicted, as the sweeps predict a new tool. By default
    the folds are the offsets whose removal leaves every offset coordinate that varies in the set
    still varying (``extrapolating_folds``): the held-out tool is then an extrapolation along
    directions the training tools still span, as the test tools are, not a guess about an input
    that never varied. For the paper's set (default, x-off, y-off, z-off) that is ``default`` alone:
    x-off, y-off and z-off are the only tools that vary x, y and z.
``extrapolate`` (spatial and tool extrapolation, both inside the training data)
    one split per outer cap (``caps``, ``cap``) plus the ``offset-out`` folds (unless
    ``tool_weight`` is 0). A cap split holds
    out, in every offset's segment, the samples where the right tool tip (the hand the spatial
    sweep moves) lies beyond ``cap`` x the pattern's radius from its circle's centre along one
    direction (``up`` +z, ``down`` -z, ``out`` away from the body axis, ``in`` towards it), and
    trains on the rest, so each held-out chunk lies outside the training part's hull along that
    direction, as the spatial sweep's larger circles lie outside the training circle. The cap
    splits share ``1 - tool_weight`` of the value, the tool folds ``tool_weight`` (``Split.weight``).

Options in YAML: ``objective: {kind: extrapolate, caps: [up, down, out, in], cap: 0.8,
folds: [default], free_run: 0.1}`` (every key but ``kind`` optional); on the command line
``extrapolate[:FOLD,...][;caps=up,out][;cap=0.8][;tool_weight=0.5][;tool_fold=largest][;free_run=0.1]``.
``tool_weight`` is the tool folds' share of the value (default one half; 0: caps only, the folds
not even trained).

``tool_fold`` (``offset-out`` / ``extrapolate`` without named folds) picks the tool fold:
``spanning`` (default) the ``extrapolating_folds``; ``largest`` the one training offset whose
right tool is the longest (``largest_fold``: largest ``|o_right|``; ``x-off``, 10 cm, in the
paper's set), so the held-out tool lies beyond every training tool in length, as the tool sweep's
3x tools do. For the paper's set this fold leaves x-off out, and with it the only training tool
that varies x: the held-out x change is an input the network never saw vary.

``free_run`` (any kind; default 0, off) adds a stability term: every trained network also runs
freely through every whole training segment it trained on (``free_run_score``: reset, settle,
one step per sample over the segment's n samples, as a sweep runs a case), and the worst
segment's mean error over all the trial's networks, times ``free_run``, is added to the value:

    value = sum_s w_s * score_s / sum_s w_s + free_run * max_{seed, split, segment} e_free

A network that falls into a wrong attractor during a long run (errors of decimetres on the
training pattern itself, seen on the sweeps but not on short held-out chunks) is flagged by it;
for a stable network it is a small near-constant (the training error under the test protocol).

The score of a split is the mean eq. (6) tool-tip error (m) over its held-out chunks, each chunk
predicted through ``model.predict`` on its own (reset, settle on its first sample, one step per
sample), so a recurrent model's start-up transient counts; the objective's value is the mean over
its splits (and seeds).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import lightning as L
import torch
from torch.utils.data import DataLoader, TensorDataset

from torchrc.data.inputs import split_inputs
from torchrc.data.module import SequenceDataset
from torchrc.errors import SearchSpaceError
from torchrc.robot.metrics import tool_tip_distances

__all__ = ["CAP", "CAPS", "HOLD", "TOOL_FOLDS", "TOOL_WEIGHT", "OBJECTIVES", "cap_mask", "Objective",
           "Split", "HoldoutData", "extrapolating_folds", "largest_fold", "chunk_errors",
           "free_run_score", "holdout_score", "split_score", "train_index"]

#: held-out samples at the end of every offset's segment (12.5 % of 256)
HOLD = 32
#: the validation schemes (``Objective`` ``kind``)
OBJECTIVES = ("holdout", "offset-out", "extrapolate")
#: the directions of the ``extrapolate`` caps, in the right tool tip's circle plane
CAPS = ("up", "down", "out", "in")
#: default cap threshold: held out beyond this fraction of the pattern's radius
CAP = 0.8
#: default share of the tool folds in the ``extrapolate`` value
TOOL_WEIGHT = 0.5
#: how the tool fold is picked when no folds are named (``Objective`` ``tool_fold``; first: default)
TOOL_FOLDS = ("spanning", "largest")
_OPTIONS = {"kind", "folds", "caps", "cap", "tool_weight", "tool_fold", "free_run"}
_NUMBERS = ("cap", "tool_weight", "free_run")


def train_index(total: int, n: int) -> torch.Tensor:
    """Indices of the ``holdout`` training part: the first ``n - HOLD`` of every segment.

    Parameters
    ----------
    total : int
        Samples of the training set.
    n : int
        Samples per offset segment.

    Returns
    -------
    torch.Tensor, shape (total / n * (n - HOLD),)
        int64 indices in time order.

    Raises
    ------
    ValueError
        If the segments leave nothing to train on or do not tile ``total``.
    """
    if n <= HOLD or total % n:
        raise ValueError(f"segments of {n} samples (of {total}) leave nothing to train on "
                         f"with {HOLD} held out")
    return torch.cat([torch.arange(k, k + n - HOLD) for k in range(0, total, n)])


def extrapolating_folds(names: list[str], offsets: torch.Tensor) -> list[str]:
    """The training offsets that can be left out without losing a direction of variation.

    Parameters
    ----------
    names : list of str
        The offsets' names (K).
    offsets : torch.Tensor, shape (K, 2, 3)
        Each segment's [left, right] tool offset (m).

    Returns
    -------
    list of str
        Names of the offsets j such that every coordinate that varies over all K offsets still
        varies over the other K - 1 (in the given order).
    """
    flat = torch.as_tensor(offsets, dtype=torch.float64).reshape(len(names), -1)

    def varying(x: torch.Tensor) -> torch.Tensor:
        return (x.max(0).values - x.min(0).values) > 1e-12

    full = varying(flat)
    return [name for j, name in enumerate(names)
            if torch.equal(varying(torch.cat([flat[:j], flat[j + 1:]])), full)]


def largest_fold(names: list[str], offsets: torch.Tensor) -> list[str]:
    """The training offset with the longest right tool: the ``tool_fold=largest`` fold.

    Parameters
    ----------
    names : list of str
        The offsets' names (K).
    offsets : torch.Tensor, shape (K, 2, 3)
        Each segment's [left, right] tool offset (m).

    Returns
    -------
    list of str
        The one name ``argmax_j |offsets[j, 1]|``.

    Raises
    ------
    SearchSpaceError
        If two or more offsets share the longest right tool (within 1e-9 m): name the fold then.
    """
    length = torch.linalg.vector_norm(torch.as_tensor(offsets, dtype=torch.float64)
                                      .reshape(len(names), 2, 3)[:, 1], dim=-1)
    longest = [name for name, v in zip(names, length.tolist()) if v >= float(length.max()) - 1e-9]
    if len(longest) > 1:
        raise SearchSpaceError(f"tool_fold=largest: the training offsets {longest} share the "
                               f"longest right tool ({float(length.max()):.4g} m); name the fold "
                               "instead (KIND:NAME)")
    return longest


@dataclass(frozen=True)
class Split:
    """One train / held-out split of the training set.

    Attributes
    ----------
    name : str
        ``"holdout"`` or the held-out offset's name.
    train : torch.Tensor, shape (T',)
        Indices of the training samples, in time order.
    chunks : tuple of (int, int)
        Held-out ``[start, stop)`` ranges, each predicted on its own.
    weight : float
        The split's weight in the objective's value (weighted mean over splits).
    """

    name: str
    train: torch.Tensor
    chunks: tuple[tuple[int, int], ...]
    weight: float = 1.0


def cap_mask(targets: torch.Tensor, n: int, direction: str, cap: float = CAP) -> torch.Tensor:
    """The samples whose right tool-tip target lies in one outer cap of its segment's circle.

    Per segment of ``n`` samples: centre ``c`` = the mean right target, radius ``r`` = its largest
    distance from ``c``; a sample is in the cap when ``(p - c) . e >= cap * r`` for the
    direction's unit vector ``e`` (``up`` +z, ``down`` -z, ``out`` = sign(c_y) y away from the body
    axis y = 0, ``in`` the opposite).

    Parameters
    ----------
    targets : torch.Tensor, shape (T, 2, 3)
        The training set's [left, right] targets (m), T a multiple of ``n``.
    n : int
        Samples per offset segment.
    direction : str
        One of ``CAPS``.
    cap : float
        Threshold as a fraction of the radius, in (-1, 1).

    Returns
    -------
    torch.Tensor, shape (T,)
        bool, True in the cap.

    Raises
    ------
    SearchSpaceError
        An unknown direction, a cap outside (-1, 1), or a segment whose right targets do not move.
    """
    if direction not in CAPS:
        raise SearchSpaceError(f"unknown cap direction '{direction}' (known: {list(CAPS)})")
    if not -1.0 < float(cap) < 1.0:
        raise SearchSpaceError(f"cap must be a fraction of the radius in (-1, 1), got {cap!r}")
    p = torch.as_tensor(targets, dtype=torch.float64)[:, 1].reshape(-1, n, 3)
    c = p.mean(1, keepdim=True)                                       # (K, 1, 3)
    rel = p - c
    r = torch.linalg.vector_norm(rel, dim=-1).max(1).values           # (K,)
    if bool((r <= 1e-9).any()):
        raise SearchSpaceError("the extrapolate objective needs a moving right target in every "
                               "training segment")
    e = torch.zeros(p.shape[0], 3, dtype=torch.float64)
    axis = {"up": 2, "down": 2, "out": 1, "in": 1}[direction]
    sign = -1.0 if direction in ("down", "in") else 1.0
    if axis == 1:
        sign = sign * torch.where(c[:, 0, 1] < 0, -1.0, 1.0)
    e[:, axis] = sign
    comp = (rel * e[:, None]).sum(-1) / r[:, None]                    # (K, n)
    return (comp >= float(cap)).reshape(-1)


def _runs(mask: torch.Tensor, n: int) -> tuple[tuple[int, int], ...]:
    """Contiguous ``[start, stop)`` runs of True in mask, cut at every segment boundary."""
    out, start = [], None
    for i, v in enumerate(mask.tolist() + [False]):
        if start is not None and (not v or i % n == 0):
            out.append((start, i))
            start = None
        if v and start is None and i < len(mask):
            start = i
    return tuple(out)


@dataclass(frozen=True)
class Objective:
    """A validation scheme: ``kind`` in ``OBJECTIVES``; ``folds`` the held-out offsets of
    ``offset-out`` / ``extrapolate`` (empty: ``extrapolating_folds``); ``caps`` and ``cap`` the
    outer caps of ``extrapolate`` (empty caps: all of ``CAPS``); ``tool_fold`` how the tool fold
    is picked without named folds (``TOOL_FOLDS``: ``spanning`` = ``extrapolating_folds``,
    ``largest`` = ``largest_fold``); ``free_run`` the weight of the free-run stability term (any
    kind; 0: off)."""

    kind: str = "holdout"
    folds: tuple[str, ...] = ()
    caps: tuple[str, ...] = ()
    cap: float = CAP
    tool_weight: float = TOOL_WEIGHT
    free_run: float = 0.0
    tool_fold: str = TOOL_FOLDS[0]

    def __post_init__(self) -> None:
        if self.kind not in OBJECTIVES:
            raise SearchSpaceError(f"unknown objective '{self.kind}' (known: {list(OBJECTIVES)})")
        if self.kind == "holdout" and self.folds:
            raise SearchSpaceError("the holdout objective takes no folds")
        if self.kind != "extrapolate" and (self.caps or self.cap != CAP
                                           or self.tool_weight != TOOL_WEIGHT):
            raise SearchSpaceError(f"the {self.kind} objective takes no caps (only extrapolate)")
        bad = [c for c in self.caps if c not in CAPS]
        if bad:
            raise SearchSpaceError(f"unknown cap directions {bad} (known: {list(CAPS)})")
        if len(set(self.caps)) != len(self.caps):
            raise SearchSpaceError(f"cap directions repeat: {list(self.caps)}")
        if isinstance(self.cap, bool) or not isinstance(self.cap, (int, float)) \
                or not 0.0 < float(self.cap) < 1.0:
            raise SearchSpaceError(f"cap must be a number in (0, 1) (a fraction of the training "
                                   f"pattern's radius), got {self.cap!r}")
        if isinstance(self.tool_weight, bool) or not isinstance(self.tool_weight, (int, float)) \
                or not 0.0 <= float(self.tool_weight) < 1.0:
            raise SearchSpaceError(f"tool_weight must be a number in [0, 1) (the tool folds' "
                                   f"share of the value), got {self.tool_weight!r}")
        if self.tool_weight == 0 and self.folds:
            raise SearchSpaceError("tool_weight 0 drops the tool folds; name no folds")
        if isinstance(self.free_run, bool) or not isinstance(self.free_run, (int, float)) \
                or not 0.0 <= float(self.free_run) < float("inf"):
            raise SearchSpaceError(f"free_run must be a finite number >= 0 (the weight of the "
                                   f"free-run stability term), got {self.free_run!r}")
        if self.tool_fold not in TOOL_FOLDS:
            raise SearchSpaceError(f"unknown tool_fold {self.tool_fold!r} (known: "
                                   f"{list(TOOL_FOLDS)})")
        if self.tool_fold != TOOL_FOLDS[0]:
            if self.kind == "holdout" or self.tool_weight == 0:
                raise SearchSpaceError(f"tool_fold={self.tool_fold} needs tool folds (offset-out "
                                       "or extrapolate with tool_weight > 0)")
            if self.folds:
                raise SearchSpaceError(f"tool_fold={self.tool_fold} picks the fold itself; name "
                                       f"no folds (got {list(self.folds)})")

    @classmethod
    def parse(cls, spec: object, where: str = "objective") -> Objective:
        """An objective from YAML or the command line.

        Parameters
        ----------
        spec : None, str, Objective or dict
            ``None`` or ``"holdout"``; ``"offset-out"``, ``"offset-out:x-off,z-off"``;
            ``"extrapolate[:FOLD,...][;caps=up,out][;cap=0.8][;tool_weight=0.5]``
            ``[;tool_fold=largest][;free_run=0.1]"`` (``;free_run=W`` after any kind,
            ``;tool_fold=NAME`` after offset-out or extrapolate); or a mapping with ``kind`` and
            optionally ``folds``, ``caps`` (lists of names), ``cap``, ``tool_weight``,
            ``free_run`` (numbers), ``tool_fold`` (one of ``TOOL_FOLDS``).
        where : str
            Named in the error message.

        Returns
        -------
        Objective

        Raises
        ------
        SearchSpaceError
            An unknown kind or option (named), or option values of the wrong type.
        """
        if spec is None:
            return cls()
        if isinstance(spec, cls):
            return spec
        if isinstance(spec, str):
            head, *opts = [part.strip() for part in spec.split(";")]
            kind, _, folds = head.partition(":")
            spec = {"kind": kind.strip(), "folds": [f.strip() for f in folds.split(",") if f.strip()]}
            for opt in opts:
                key, eq, value = opt.partition("=")
                key = key.strip()
                if not eq or key not in ("caps", "tool_fold") + _NUMBERS:
                    raise SearchSpaceError(f"{where}: unknown option '{opt}' (options: caps=NAME,..."
                                           f", cap=FRACTION, tool_weight=SHARE, tool_fold="
                                           f"{'|'.join(TOOL_FOLDS)} and free_run=WEIGHT)")
                if key == "caps":
                    spec["caps"] = [c.strip() for c in value.split(",") if c.strip()]
                elif key == "tool_fold":
                    spec["tool_fold"] = value.strip()
                else:
                    try:
                        spec[key] = float(value)
                    except ValueError:
                        raise SearchSpaceError(f"{where}: {key} must be a number, got "
                                               f"{value!r}") from None
        needs = ("needs 'holdout', 'offset-out[:NAME,...]', 'extrapolate[:NAME,...]' or "
                 "{kind: ..., folds: [...], caps: [...], cap: ..., free_run: ...}")
        if not isinstance(spec, dict) or "kind" not in spec:
            raise SearchSpaceError(f"{where}: {needs}, got {spec!r}")
        unknown = sorted(set(spec) - _OPTIONS)
        if unknown:
            raise SearchSpaceError(f"{where}: unknown option(s) {unknown} (options: "
                                   f"{sorted(_OPTIONS)}); {needs}")
        lists = {}
        for key in ("folds", "caps"):
            items = spec.get(key) or []
            if not isinstance(items, list) or not all(isinstance(f, str) and f for f in items):
                raise SearchSpaceError(f"{where}: {key} must be a list of names, got {items!r}")
            lists[key] = tuple(items)
        try:
            return cls(str(spec["kind"]), lists["folds"], lists["caps"], spec.get("cap", CAP),
                       spec.get("tool_weight", TOOL_WEIGHT), spec.get("free_run", 0.0),
                       spec.get("tool_fold", TOOL_FOLDS[0]))
        except SearchSpaceError as exc:
            raise SearchSpaceError(f"{where}: {exc}") from None

    def __str__(self) -> str:
        text = self.kind + (":" + ",".join(self.folds) if self.folds else "")
        if self.caps:
            text += ";caps=" + ",".join(self.caps)
        if self.cap != CAP:
            text += f";cap={self.cap:g}"
        if self.tool_weight != TOOL_WEIGHT:
            text += f";tool_weight={self.tool_weight:g}"
        if self.tool_fold != TOOL_FOLDS[0]:
            text += f";tool_fold={self.tool_fold}"
        if self.free_run:
            text += f";free_run={self.free_run:g}"
        return text

    def describe(self) -> str:
        """One line for headers and reports."""
        text = self._describe_splits()
        if self.free_run:
            text += (f", plus {self.free_run:g} x the worst free run of a whole training segment "
                     "(stability)")
        return text

    def _describe_splits(self) -> str:
        if self.kind == "holdout":
            return f"hold-out (last {HOLD} samples of each training offset)"
        picked = "the longest training tool" if self.tool_fold == "largest" else \
            "the offsets whose removal keeps every direction of variation"
        tools = "leave-one-offset-out (" + (", ".join(self.folds) or picked) + ")"
        if self.kind == "offset-out":
            return tools
        caps = (f"extrapolation: the right target's outer caps beyond {self.cap:g} x radius ("
                + ", ".join(self.caps or CAPS) + ")")
        if self.tool_weight == 0:
            return caps
        return caps + f" and {tools}, weight {self.tool_weight:g}"

    def splits(self, names: list[str], n: int, offsets: torch.Tensor | None = None,
               targets: torch.Tensor | None = None) -> list[Split]:
        """The splits of a training set of ``len(names)`` segments of ``n`` samples.

        Parameters
        ----------
        names : list of str
            The offsets' names, one segment each, in order (``TrainingSet.names``).
        n : int
            Samples per segment.
        offsets : torch.Tensor, shape (K, 2, 3), optional
            Each segment's tool offset; needed by ``offset-out`` / ``extrapolate`` without
            explicit folds.
        targets : torch.Tensor, shape (K * n, 2, 3), optional
            The training set's targets; needed by ``extrapolate``.

        Returns
        -------
        list of Split
            One for ``holdout``; one per fold for ``offset-out``; one per cap, then one per fold
            for ``extrapolate``.

        Raises
        ------
        SearchSpaceError
            A fold that is not an offset of the set, fewer than two offsets, no offset that can
            be left out without losing a direction of variation (name folds then), missing
            targets, or a cap that holds out nothing or everything.
        """
        total = len(names) * n
        if self.kind == "holdout":
            return [Split("holdout", train_index(total, n),
                          tuple((k + n - HOLD, k + n) for k in range(0, total, n)))]
        tools = [] if self.tool_weight == 0 else self._tool_splits(names, n, offsets)
        if self.kind == "offset-out":
            return tools
        if targets is None:
            raise SearchSpaceError("the extrapolate objective needs the training set's targets")
        caps = []
        for direction in self.caps or CAPS:
            held = cap_mask(targets, n, direction, self.cap)
            if not bool(held.any()) or bool(held.all()):
                raise SearchSpaceError(f"the {direction} cap beyond {self.cap:g} x radius holds "
                                       f"out {int(held.sum())} of {total} samples; choose "
                                       "another cap")
            caps.append(Split(f"cap-{direction}", torch.nonzero(~held).reshape(-1),
                              _runs(held, n)))
        w = float(self.tool_weight)
        return ([replace(sp, weight=(1 - w) / len(caps)) for sp in caps]
                + [replace(sp, weight=w / len(tools)) for sp in tools])

    def _tool_splits(self, names: list[str], n: int, offsets: torch.Tensor | None) -> list[Split]:
        """The leave-one-offset-out splits (``folds`` or ``extrapolating_folds``)."""
        if len(names) < 2:
            raise SearchSpaceError(f"the {self.kind} objective needs at least two training "
                                   "offsets")
        unknown = [f for f in self.folds if f not in names]
        if unknown:
            raise SearchSpaceError(f"objective folds {unknown} are not training offsets "
                                   f"(the training set has {list(names)})")
        folds = list(self.folds)
        if not folds:
            if offsets is None:
                raise SearchSpaceError(f"{self.kind} without folds needs the segments' offsets")
            pick = largest_fold if self.tool_fold == "largest" else extrapolating_folds
            folds = pick(list(names), offsets)
            if not folds:
                raise SearchSpaceError(f"no training offset of {list(names)} can be left out "
                                       "without losing a direction of variation; name the folds "
                                       f"({self.kind}:NAME,...)")
        out = []
        for name in folds:
            j = list(names).index(name)
            keep = [torch.arange(i * n, (i + 1) * n) for i in range(len(names)) if i != j]
            out.append(Split(name, torch.cat(keep), ((j * n, (j + 1) * n),)))
        return out


class HoldoutData(L.LightningDataModule):
    """A configured ``PaperData`` restricted to one split's training part, served the same way.

    ``mode="sequence"``: one batch ``(u (T', 12), d (T', n_joints))`` per epoch in time order;
    ``"samples"``: shuffled batches of ``batch_size`` seeded by ``seed``.

    Parameters
    ----------
    base : torchrc.data.PaperData
        The configured data module (its ``mode``, ``batch_size``, ``seed`` are kept).
    split : Split, optional
        Default: the ``holdout`` split.

    Attributes
    ----------
    u, d : torch.Tensor, shape (T', 12), (T', n_joints)
        The training part.
    u_all : torch.Tensor, shape (T, 12)
        The whole training set's inputs.
    segment_length : int
        Samples per offset segment.
    names : list of str
        The offsets' names.
    split : Split
    """

    def __init__(self, base: L.LightningDataModule, split: Split | None = None) -> None:
        super().__init__()
        base.setup("fit")
        self.mode, self.batch_size, self.seed = base.mode, base.batch_size, base.seed
        self.u_all, d_all = base.u, base.d
        self.segment_length = int(base.data.segment_length)
        self.names = list(base.data.names)
        self.split = split if split is not None else \
            Objective().splits(self.names, self.segment_length)[0]
        idx = self.split.train
        self.u, self.d = self.u_all[idx], d_all[idx]

    def train_dataloader(self) -> DataLoader:
        """The training part as ``PaperData`` serves it (see the class docstring)."""
        if self.mode == "sequence":
            return DataLoader(SequenceDataset(self.u, self.d), batch_size=None, shuffle=False,
                              collate_fn=tuple)
        g = torch.Generator().manual_seed(self.seed)
        return DataLoader(TensorDataset(self.u, self.d), batch_size=self.batch_size, shuffle=True,
                          generator=g)

    def score(self, model: L.LightningModule) -> float:
        """``split_score`` of a model on this split's held-out chunks.

        Parameters
        ----------
        model : torchrc.models.base.IKModel
            The trained (or training) model.

        Returns
        -------
        float
            The mean eq. (6) error (m).
        """
        return split_score(model, self.u_all, self.split.chunks)

    def free_run_score(self, model: L.LightningModule) -> float:
        """``free_run_score`` of a model on this split's trained segments.

        Parameters
        ----------
        model : torchrc.models.base.IKModel
            The trained model.

        Returns
        -------
        float
            The worst trained segment's mean free-run error (m).
        """
        return free_run_score(model, self.u_all, self.segment_length, self.split.train)


@torch.no_grad()
def chunk_errors(model: L.LightningModule, u: torch.Tensor,
                 chunks: tuple[tuple[int, int], ...]) -> torch.Tensor:
    """Each chunk's mean eq. (6) tool-tip error (m), each chunk predicted on its own.

    The global torch RNG and the model's train/eval mode are left as they were, so scoring during
    training does not change the training.

    Parameters
    ----------
    model : torchrc.models.base.IKModel
        Anything with ``predict(targets, offsets)`` and ``robot``.
    u : torch.Tensor, shape (T, 12)
        Raw inputs of the whole training set.
    chunks : tuple of (int, int)
        ``[start, stop)`` ranges of u (at least one).

    Returns
    -------
    torch.Tensor, shape (len(chunks),)
        The chunks' mean errors (NaN/inf where the model's output is).
    """
    was_training = model.training
    model.eval()
    try:
        with torch.random.fork_rng(devices=[]):
            errs = []
            for a, b in chunks:
                targets, offsets = split_inputs(u[a:b])
                q = model.predict(targets, offsets)
                errs.append(tool_tip_distances(model.robot, q, targets, offsets).mean())
    finally:
        model.train(was_training)
    return torch.stack(errs)


def split_score(model: L.LightningModule, u: torch.Tensor,
                chunks: tuple[tuple[int, int], ...]) -> float:
    """Mean eq. (6) tool-tip error (m) over held-out chunks of u, each predicted on its own.

    Parameters
    ----------
    model : torchrc.models.base.IKModel
        Anything with ``predict(targets, offsets)`` and ``robot``.
    u : torch.Tensor, shape (T, 12)
        Raw inputs of the whole training set.
    chunks : tuple of (int, int)
        ``[start, stop)`` ranges of u.

    Returns
    -------
    float
        The mean over chunks of each chunk's mean error (``chunk_errors``; NaN/inf if the
        model's output is).
    """
    return float(chunk_errors(model, u, chunks).mean())


def free_run_score(model: L.LightningModule, u: torch.Tensor, n: int, train: torch.Tensor) -> float:
    """The worst free run of a whole training segment: the stability term of ``free_run``.

    Every segment of ``n`` samples that holds at least one training sample of the split is
    predicted whole, on its own (reset, settle, one step per sample: a long run, as a sweep runs
    a case); the score is the largest segment mean error.

    Parameters
    ----------
    model : torchrc.models.base.IKModel
        Anything with ``predict(targets, offsets)`` and ``robot``.
    u : torch.Tensor, shape (T, 12)
        Raw inputs of the whole training set (T a multiple of n).
    n : int
        Samples per offset segment.
    train : torch.Tensor, shape (T',)
        The split's training indices (``Split.train``).

    Returns
    -------
    float
        ``max_k mean_t e(k, t)`` over the trained segments k (m; NaN/inf if the model's output is).

    Raises
    ------
    ValueError
        If the segments do not tile u or the split trains on nothing.
    """
    if n < 1 or len(u) % n or len(train) == 0:
        raise ValueError(f"free_run_score needs segments of n samples tiling u ({len(u)} samples, "
                         f"n={n}) and a non-empty training part")
    segs = sorted({int(i) // n for i in torch.as_tensor(train).tolist()})
    errs = chunk_errors(model, u, tuple((k * n, (k + 1) * n) for k in segs))
    return float(errs.max()) if bool(torch.isfinite(errs).all()) else float("inf")


def holdout_score(model: L.LightningModule, u: torch.Tensor, n: int) -> float:
    """``split_score`` on the ``holdout`` tails of a training set.

    Parameters
    ----------
    model : torchrc.models.base.IKModel
        Anything with ``predict(targets, offsets)`` and ``robot``.
    u : torch.Tensor, shape (T, 12)
        Raw inputs of the whole training set.
    n : int
        Samples per offset segment.

    Returns
    -------
    float
        The mean eq. (6) error (m) over the last ``HOLD`` samples of every segment.
    """
    return split_score(model, u, tuple((k, k + HOLD) for k in range(n - HOLD, len(u), n)))
