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

from pctl_varpomdp.errors import PctlVarpomdpError

Emission = Literal["ar", "gaussian"]
IntervalBound = Literal["beta-binomial", "binomial", "hoeffding-anytime", "hoeffding"]
EMISSIONS: tuple[str, ...] = get_args(Emission)
INTERVAL_BOUNDS: tuple[str, ...] = get_args(IntervalBound)


def _int(name: str, value, *, minimum: int, what: str = "") -> int:
    # ints and numpy integers (they have __index__); bools and floats such as 1.5 are refused
    if isinstance(value, bool) or not hasattr(value, "__index__"):
        raise PctlVarpomdpError(f"{name} must be an integer >= {minimum}{what}, got {value!r}")
    if int(value) < minimum:
        raise PctlVarpomdpError(f"{name} must be >= {minimum}{what}, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class LearnOptions:
    """Everything one learning run may be told; ``LearnOptions()`` are the defaults.

    ``order`` r of the AR modes; ``emission`` "ar" or "gaussian" (zero-lag modes: the HMM
    baseline); ``iterations`` MCMC sweeps per chain and ``chains`` independent chains (the best by
    joint log probability is reported); ``seed`` of every random draw; ``init_features`` contiguous
    blocks per series at the start, each its own mode (None: ``max(5, ceil(30 / N))`` for N
    series); ``max_time`` wall-clock seconds for the whole fit (None: no limit); ``min_mode_rows``:
    modes used on fewer rows are merged into their best-fitting kept mode; ``delta``: all transition
    intervals hold together with probability >= 1 - delta (conditional on the segmentation);
    ``interval`` the interval formula (docs/learning.md); ``labels`` label name -> learned mode ids;
    ``given_segmentation`` a SEG.json path whose segmentation replaces the sampler; ``anneal`` sweeps
    over which the split-merge proposal's Hastings factor is annealed in (Hughes, Fox & Sudderth),
    within the burn-in (at most iterations / 2; 0: off).
    """

    order: int = 1
    emission: Emission = "ar"
    iterations: int = 300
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
        if self.emission not in EMISSIONS:
            raise PctlVarpomdpError(f"emission must be one of {', '.join(map(repr, EMISSIONS))}, got {self.emission!r}")
        set_("order", _int("order", self.order, minimum=0))
        if self.order == 0 and self.emission == "ar" and self.given_segmentation is None:
            raise PctlVarpomdpError("order 0 has no lags: use order 1 (or more) for AR modes, or emission "
                                    "gaussian for zero-lag modes")
        set_("iterations", _int("iterations", self.iterations, minimum=1))
        set_("chains", _int("chains", self.chains, minimum=1))
        set_("seed", _int("seed", self.seed, minimum=0))
        if self.init_features is not None:
            set_("init_features", _int("init_features", self.init_features, minimum=1,
                                       what=" (blocks per series at the start)"))
        if self.max_time is not None:
            try:
                seconds = float(self.max_time)
            except (TypeError, ValueError):
                seconds = math.nan
            if not (math.isfinite(seconds) and seconds > 0):
                raise PctlVarpomdpError(f"max_time must be a positive number of seconds, got {self.max_time!r}")
            set_("max_time", seconds)
        set_("min_mode_rows", _int("min_mode_rows", self.min_mode_rows, minimum=0))
        try:
            delta = float(self.delta)
        except (TypeError, ValueError):
            delta = math.nan
        if not 0.0 < delta < 1.0:
            raise PctlVarpomdpError(f"delta must be in (0, 1), got {self.delta!r}")
        set_("delta", delta)
        if self.interval not in INTERVAL_BOUNDS:
            raise PctlVarpomdpError(f"interval must be one of {', '.join(map(repr, INTERVAL_BOUNDS))}, "
                                    f"got {self.interval!r}")
        set_("labels", _labels(self.labels))
        if self.given_segmentation is not None:
            set_("given_segmentation", str(self.given_segmentation))
        set_("anneal", _int("anneal", self.anneal, minimum=0))
        if self.anneal > self.iterations // 2:
            raise PctlVarpomdpError(f"anneal {self.anneal}: annealing must end within the burn-in, 0 to "
                                    f"{self.iterations // 2} sweeps for iterations {self.iterations}")

    @staticmethod
    def setting_names() -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(LearnOptions))

    def with_(self, **settings: Any) -> "LearnOptions":
        """A copy with settings replaced, validated again."""
        unknown = sorted(set(settings) - set(self.setting_names()))
        if unknown:
            raise PctlVarpomdpError(f"unknown learning setting(s) {', '.join(unknown)}; the settings are "
                                    f"{', '.join(self.setting_names())}")
        return dataclasses.replace(self, **settings) if settings else self

    def label_map(self) -> dict[str, list[int]]:
        return {name: list(ids) for name, ids in self.labels}


def _labels(value) -> tuple[tuple[str, tuple[int, ...]], ...]:
    """``{"off_lane": [2, 3]}`` or pairs -> ``(("off_lane", (2, 3)),)``; mode ids are checked against
    the learned modes later (their number is known only after sampling)."""
    items = value.items() if isinstance(value, Mapping) else value
    out = []
    try:
        for name, ids in items:
            ids = (ids,) if hasattr(ids, "__index__") else tuple(ids)
            out.append((str(name), tuple(_int(f"labels[{name!r}]", i, minimum=0) for i in ids)))
    except (TypeError, ValueError):
        raise PctlVarpomdpError(f"labels must map label names to lists of mode ids, got {value!r}") from None
    return tuple(out)


def as_flags(message: str, names: Sequence[str] = ()) -> str:
    """``message`` with every setting name (and every one of ``names``) spelled as the CLI flag
    (``max_time`` -> ``--max-time``)."""
    words = re.compile(r"(?<![\w-])(" + "|".join((*LearnOptions.setting_names(), *names)) + r")\b")
    return words.sub(lambda m: "--" + m.group(1).replace("_", "-"), message)
