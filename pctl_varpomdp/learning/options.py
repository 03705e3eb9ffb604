"""The settings of one learning run, as one frozen, validated value.

:class:`LearnOptions` is to :func:`~pctl_varpomdp.learning.pipeline.learn` what
:class:`~pctl_varpomdp.checking.options.CheckOptions` is to ``check``: every setting and its default
in one place, validated once when the value is built, with messages that start with the setting's
name (the CLI turns them into flags with :func:`as_flags`).  ``learn``, ``learn_model``, the
``learn`` and ``demo`` commands and :meth:`BpArHmm.from_options
<pctl_varpomdp.learning.bparhmm.BpArHmm.from_options>` all read it; the ``learn`` command's flags
are its field names.

This module imports nothing heavy: the CLI reads its ``Literal`` choices for ``--help``.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from typing import Any, Literal, Mapping, Sequence, get_args

from pctl_varpomdp.errors import OptionError, PctlVarpomdpError

Emission = Literal["ar", "gaussian"]
IntervalBound = Literal["beta-binomial", "binomial", "hoeffding-anytime", "hoeffding"]
EMISSIONS: tuple[str, ...] = get_args(Emission)
INTERVAL_BOUNDS: tuple[str, ...] = get_args(IntervalBound)


def _int(name: str, value, *, minimum: int, what: str = "") -> int:
    # ints and numpy integers (they have __index__); bools and floats such as 1.5 are refused
    if isinstance(value, bool) or not hasattr(value, "__index__"):
        raise OptionError(f"{name} must be an integer >= {minimum}{what}, got {value!r}")
    if int(value) < minimum:
        raise OptionError(f"{name} must be >= {minimum}{what}, got {value!r}")
    return int(value)


def _positive(name: str, value, *, what: str = "a positive number") -> float:
    """``value`` as a finite float > 0 (numpy scalars too; bools and strings are refused)."""
    try:
        number = math.nan if isinstance(value, (bool, str)) else float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not (math.isfinite(number) and number > 0):
        raise OptionError(f"{name} must be {what}, got {value!r}")
    return number


def _flag(name: str, value) -> bool:
    # True/False and numpy bools (they have .item()); 0, 1 and strings such as "no" are refused
    value = value.item() if hasattr(value, "item") else value
    if not isinstance(value, bool):
        raise OptionError(f"{name} must be True or False, got {value!r}")
    return value


@dataclass(frozen=True)
class LearnOptions:
    """Everything one learning run may be told; ``LearnOptions()`` are the defaults.

    ``order`` r of the AR modes; ``emission`` "ar" or "gaussian" (zero-lag modes: the HMM
    baseline); ``iterations`` MCMC sweeps per chain, the first ``burn_in`` (None: ``iterations //
    2``) not used for the reported sample, and ``chains`` independent chains (the best by
    joint log probability is reported); ``seed`` of every random draw; ``init_features`` contiguous
    blocks per series at the start, each its own mode (None: ``max(5, ceil(30 / N))`` for N
    series); ``max_time`` wall-clock seconds for the whole fit (None: no limit); ``min_mode_rows``:
    modes used on fewer rows are merged into their best-fitting kept mode; ``delta``: all transition
    intervals hold together with probability >= 1 - delta (conditional on the segmentation);
    ``interval`` the interval formula (docs/learning.md); ``labels`` label name -> learned mode ids;
    ``given_segmentation`` a SEG.json path whose segmentation replaces the sampler; ``anneal`` sweeps
    over which the split-merge proposal's Hastings factor is annealed in (Hughes, Fox & Sudderth),
    within the burn-in (0: off).  The sampler's own hyperparameters are :class:`SamplerOptions`.
    """

    order: int = 1
    emission: Emission = "ar"
    iterations: int = 300
    burn_in: int | None = None
    chains: int = 4
    seed: int = 0
    init_features: int | None = None
    max_time: float | None = 240.0
    min_mode_rows: int = 0
    delta: float = 0.01
    interval: IntervalBound = "beta-binomial"
    labels: tuple[tuple[str, tuple[int, ...]], ...] = ()
    given_segmentation: str | None = None
    anneal: int = 0

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        _choice("emission", self.emission, EMISSIONS)
        set_("order", _int("order", self.order, minimum=0))
        if self.order == 0 and self.emission == "ar" and self.given_segmentation is None:
            raise OptionError("order 0 has no lags: use order 1 (or more) for AR modes, or emission "
                              "gaussian for zero-lag modes")
        set_("iterations", _int("iterations", self.iterations, minimum=1))
        if self.burn_in is not None:
            set_("burn_in", _int("burn_in", self.burn_in, minimum=0))
            if self.burn_in >= self.iterations:
                raise OptionError(f"burn_in must be smaller than iterations ({self.iterations}), got {self.burn_in!r}")
        set_("chains", _int("chains", self.chains, minimum=1))
        set_("seed", _int("seed", self.seed, minimum=0))
        if self.init_features is not None:
            set_("init_features", _int("init_features", self.init_features, minimum=1,
                                       what=" (blocks per series at the start)"))
        if self.max_time is not None:
            set_("max_time", _positive("max_time", self.max_time, what="a positive number of seconds"))
        set_("min_mode_rows", _int("min_mode_rows", self.min_mode_rows, minimum=0))
        delta = _positive("delta", self.delta, what="in (0, 1)")
        if delta >= 1.0:
            raise OptionError(f"delta must be in (0, 1), got {self.delta!r}")
        set_("delta", delta)
        _choice("interval", self.interval, INTERVAL_BOUNDS)
        set_("labels", _labels(self.labels))
        if self.given_segmentation is not None:
            set_("given_segmentation", str(self.given_segmentation))
        set_("anneal", _int("anneal", self.anneal, minimum=0))
        if self.anneal > self.burn_sweeps:
            raise OptionError(f"anneal {self.anneal}: annealing must end within the burn-in, 0 to "
                              f"{self.burn_sweeps} sweeps for iterations {self.iterations}"
                              + ("" if self.burn_in is None else f" and burn_in {self.burn_in}"))

    @property
    def burn_sweeps(self) -> int:
        """The burn-in in sweeps: ``burn_in``, or half the iterations."""
        return self.iterations // 2 if self.burn_in is None else self.burn_in

    @staticmethod
    def setting_names() -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(LearnOptions))

    def with_(self, **settings: Any) -> "LearnOptions":
        """A copy with settings replaced, validated again."""
        unknown = sorted(set(settings) - set(self.setting_names()))
        if unknown:
            raise OptionError(f"unknown learning setting(s) {', '.join(unknown)}; the settings are "
                              f"{', '.join(self.setting_names())}")
        return dataclasses.replace(self, **settings) if settings else self

    def label_map(self) -> dict[str, list[int]]:
        return {name: list(ids) for name, ids in self.labels}


@dataclass(frozen=True)
class SamplerOptions:
    """The BP-AR-HMM sampler's own hyperparameters; ``SamplerOptions()`` are the defaults, which
    every ``learn`` run uses.  Their meaning is in :class:`~pctl_varpomdp.learning.bparhmm.BpArHmm`,
    whose parameters of these names they are; validated once, here, like :class:`LearnOptions`."""

    n_jobs: int | None = None
    standardize: bool = True
    gamma: float = 5.0
    c: float = 1.0
    alpha: float = 1.0
    kappa: float = 25.0
    sample_hyper: bool = True
    split_merge: int = 3
    k0: float = 0.015
    k0_offset: float = 0.5
    s0_scale: float = 0.5
    nu0: float | None = None
    merge_refine: bool = True
    refine_small: int | Literal["auto"] | None = "auto"
    burn_in_refine: bool = True
    burn_in_split: bool = False   # measured on mocap6, not the default: docs/learning.md

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        if self.n_jobs is not None:
            set_("n_jobs", _int("n_jobs", self.n_jobs, minimum=1))
        for name in ("standardize", "sample_hyper", "merge_refine", "burn_in_refine", "burn_in_split"):
            set_(name, _flag(name, getattr(self, name)))
        for name in ("gamma", "c", "alpha", "kappa", "k0", "k0_offset", "s0_scale"):
            set_(name, _positive(name, getattr(self, name)))
        if self.nu0 is not None:
            set_("nu0", _positive("nu0", self.nu0))
        set_("split_merge", _int("split_merge", self.split_merge, minimum=0))
        if self.refine_small not in ("auto", None):
            set_("refine_small", _int("refine_small", self.refine_small, minimum=1, what=' (or "auto" or None)'))

    @staticmethod
    def setting_names() -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(SamplerOptions))


def _choice(name: str, value, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise OptionError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")


def _labels(value) -> tuple[tuple[str, tuple[int, ...]], ...]:
    """``{"off_lane": [2, 3]}`` or pairs -> ``(("off_lane", (2, 3)),)``; mode ids are checked against
    the learned modes later (their number is known only after sampling)."""
    items = value.items() if isinstance(value, Mapping) else value
    out = []
    try:
        for name, ids in items:
            ids = (ids,) if hasattr(ids, "__index__") else tuple(ids)
            out.append((str(name), tuple(_int(f"labels[{name!r}]", i, minimum=0) for i in ids)))
    except (TypeError, ValueError) as err:
        if isinstance(err, OptionError):
            raise
        raise OptionError(f"labels must map label names to lists of mode ids, got {value!r}") from None
    return tuple(out)


def as_flags(message: str, names: Sequence[str] = ()) -> str:
    """``message`` with every setting name (and every one of ``names``) spelled as the CLI flag
    (``max_time`` -> ``--max-time``)."""
    return renamed(message, {n: "--" + n.replace("_", "-") for n in (*LearnOptions.setting_names(), *names)})


def renamed(message: str, names: Mapping[str, str]) -> str:
    """``message`` with every setting name that is a key of ``names`` spelled as its value."""
    words = re.compile(r"(?<![\w-])(" + "|".join(map(re.escape, names)) + r")\b")
    return words.sub(lambda m: names[m.group(1)], message)
