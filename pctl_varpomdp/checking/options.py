"""The settings of one check, as one frozen, validated value.

:class:`CheckOptions` is to :func:`~pctl_varpomdp.checking.check` what stormpy's
``Environment`` is to its model checker: every knob in one place, the PBVI
planner's own settings nested in :class:`PbviSettings`, validated once when the
value is built.  ``check(model, f, options=...)`` takes it whole;
``check(model, f, belief_points=32)`` and the CLI give *flat* overrides by field
name (:meth:`CheckOptions.with_`), so a new option is a field here and a flag in
``cli/check.py``, nothing in between.

This module imports nothing heavy: the CLI reads its ``Literal`` choices for
``--help``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Literal, Mapping, get_args

from pctl_varpomdp.errors import CheckError

# where PBVI's belief points come from (checking/beliefset.py draws them in this order)
BELIEF_SOURCES = ("initial", "user", "vertices", "random", "simulated", "expansion")

PbviMode = Literal["history", "paper"]
IntervalPolicy = Literal["robust", "exclude", "point"]
Progress = Callable[[str], None]
"""``progress(message)``: "PBVI (history mode): stage t of k", "policy evaluation: i of N episodes"."""

PBVI_MODES: tuple[str, ...] = get_args(PbviMode)
INTERVAL_POLICIES: tuple[str, ...] = get_args(IntervalPolicy)


def _positive_int(name: str, value) -> int:
    # ints and numpy integers (they have __index__); bools and floats such as 1.5 are refused
    if isinstance(value, bool) or not hasattr(value, "__index__") or int(value) < 1:
        raise CheckError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _positive_float(name: str, value, hint: str) -> float:
    try:
        out = float(value) if not isinstance(value, bool) else math.nan
    except (TypeError, ValueError):
        out = math.nan
    if not (math.isfinite(out) and out > 0.0):
        raise CheckError(f"{name} must be a positive finite number ({hint}), got {value!r}")
    return out


def _choice(name: str, value, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise CheckError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return str(value)


@dataclass(frozen=True)
class PbviSettings:
    """Settings of the PBVI planner (partially observable models only).

    ``mode``: "history" (belief points carry observation histories; the default,
    never worse than "paper" on the benchmark models) or "paper" (the source
    paper's history-free Algorithm 1).  ``belief_points`` M per stage, ``samples`` L
    observation samples per state and stage, ``belief_sources`` where belief points
    come from (see ``checking/beliefset.py``), ``user_beliefs`` extra points as rows
    of probabilities (M', S), ``block_bytes`` the size of one score block.
    """

    mode: PbviMode = "history"
    belief_points: int = 64
    samples: int = 200
    belief_sources: tuple[str, ...] = BELIEF_SOURCES
    user_beliefs: tuple[tuple[float, ...], ...] | None = None
    block_bytes: int = 4 << 20

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        set_("mode", _choice("mode", self.mode, PBVI_MODES))
        set_("belief_points", _positive_int("belief_points", self.belief_points))
        set_("samples", _positive_int("samples", self.samples))
        set_("block_bytes", _positive_int("block_bytes", self.block_bytes))
        sources = (self.belief_sources,) if isinstance(self.belief_sources, str) else tuple(self.belief_sources)
        bad = [s for s in sources if s not in BELIEF_SOURCES]
        if bad or not sources:
            raise CheckError(f"belief_sources: unknown or no source(s) {bad}; choose from {', '.join(BELIEF_SOURCES)}")
        set_("belief_sources", sources)
        if self.user_beliefs is not None:
            set_("user_beliefs", _belief_rows(self.user_beliefs))


def _belief_rows(value) -> tuple[tuple[float, ...], ...]:
    """Rows of probabilities as a hashable tuple; the model's state count is checked at use."""
    import numpy as np   # start-up time: the CLI builds its parser from this module without numpy

    try:
        rows = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise CheckError(f"user_beliefs must be rows of probabilities, got {value!r}") from None
    if (rows.ndim != 2 or rows.shape[0] == 0 or not np.all(np.isfinite(rows)) or (rows < 0).any()
            or not np.allclose(rows.sum(axis=1), 1.0, atol=1e-9)):
        raise CheckError(f"user_beliefs must be an (M, S) array of probability rows (one belief per row, "
                         f"each summing to 1), got shape {rows.shape}")
    return tuple(tuple(map(float, r)) for r in rows)


@dataclass(frozen=True)
class CheckOptions:
    """Everything one check may be told; ``CheckOptions()`` are the defaults.

    ``seed`` of every random draw (each property of a file and each horizon of a sweep
    gets its own ``SeedSequence(seed).spawn`` child); ``confidence`` = 1 - delta of the
    check's statistical bounds; ``episodes`` N of the Monte Carlo evaluation of a PBVI
    policy; ``unbounded_horizon``: bounded horizon of the policy/blind side of an
    unbounded U on a POMDP (None: the first of 10, 20, 40, 80 at which the fully
    observable bounded value is within 0.005 of the unbounded one);
    ``interval_policy`` on interval models: "robust" (default) also runs the policy on the
    coupling of every model inside the intervals (``checking/robust_policy.py``) and puts
    that Clopper–Pearson limit into the bracket when it is tighter (the bracket holds for
    every model inside the intervals), "exclude" keeps every policy bound out of it (exact
    sides only), "point" puts the point-model policy's limit in (the bracket then
    certifies the point model only); ``exact_only``: skip PBVI planning and simulation
    altogether (the bracket is the fully observable and blind bounds); ``data_needed``:
    project every ``unknown`` verdict on a model with recorded transition counts to more
    data (``checking/data_needed.py``); ``beam_width`` of the blind-sequence search
    when it is not exhaustive (None: 2000); ``blind_exhaustive``: False always uses the beam
    (cheaper, possibly a worse sequence; the projection's checks use it); ``initial`` the initial belief:
    None the model's b0, a state name / ``"s=p,..."`` / mapping a stated b0, ``"robust"`` every bound
    over a confidence set for b0 (``checking/initial.py``); ``time_limit`` (seconds, default 60),
    ``memory_limit`` (MiB of peak resident memory of the process and its children, default 2048)
    and ``target_width`` (None: until exact up to rounding) are the budget of the
    discrete-observation belief search per property (docs/pomdp-engine.md): it stops at the first
    of the three and returns the bracket it has; ``pbvi`` the planner's settings; ``progress``
    a callback for long runs.
    """

    seed: int = 0
    confidence: float = 0.99
    episodes: int = 10_000
    unbounded_horizon: int | None = None
    interval_policy: IntervalPolicy = "robust"
    exact_only: bool = False
    data_needed: bool = True
    beam_width: int | None = None
    blind_exhaustive: bool = True
    initial: str | Mapping[str, float] | None = None
    time_limit: float = 60.0
    memory_limit: float = 2048.0
    target_width: float | None = None
    pbvi: PbviSettings = field(default_factory=PbviSettings)
    progress: Progress | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise CheckError(f"seed must be a non-negative integer, got {self.seed!r}")
        try:
            conf = float(self.confidence)
        except (TypeError, ValueError):
            conf = math.nan
        if not 0.0 < conf < 1.0:
            raise CheckError(f"confidence must lie strictly between 0 and 1 (it is 1 - delta of the statistical "
                             f"bounds, e.g. 0.99), got {self.confidence!r}")
        set_("confidence", conf)
        set_("episodes", _positive_int("episodes", self.episodes))
        if self.unbounded_horizon is not None:
            set_("unbounded_horizon", _positive_int("unbounded_horizon", self.unbounded_horizon))
        set_("interval_policy", _choice("interval_policy", self.interval_policy, INTERVAL_POLICIES))
        if self.beam_width is not None:
            set_("beam_width", _positive_int("beam_width", self.beam_width))
        for flag in ("exact_only", "data_needed", "blind_exhaustive"):
            if not isinstance(getattr(self, flag), bool):
                raise CheckError(f"{flag} must be True or False, got {getattr(self, flag)!r}")
        if self.initial is not None and not isinstance(self.initial, (str, Mapping)):
            raise CheckError(f"initial must be 'robust', a state name, 'STATE=P,...' or a mapping state -> "
                             f"probability, got {self.initial!r}")
        set_("time_limit", _positive_float("time_limit", self.time_limit, "seconds, e.g. 60"))
        set_("memory_limit", _positive_float("memory_limit", self.memory_limit, "MiB, e.g. 2048"))
        if self.target_width is not None:
            width = _positive_float("target_width", self.target_width, "e.g. 0.01")
            if width >= 1.0:
                raise CheckError(f"target_width must lie strictly between 0 and 1 (a bracket width), got "
                                 f"{self.target_width!r}")
            set_("target_width", width)
        if not isinstance(self.pbvi, PbviSettings):
            raise CheckError(f"pbvi must be a PbviSettings, got {type(self.pbvi).__name__}")
        if self.progress is not None and not callable(self.progress):
            raise CheckError(f"progress must be a callable taking one message, got {self.progress!r}")

    @property
    def delta(self) -> float:
        """Failure probability of one statistical bound: ``1 - confidence``."""
        return 1.0 - self.confidence

    @staticmethod
    def setting_names() -> tuple[str, ...]:
        """Every flat setting name: the fields here and those of :class:`PbviSettings`."""
        own = tuple(f.name for f in dataclasses.fields(CheckOptions) if f.name != "pbvi")
        return own + tuple(f.name for f in dataclasses.fields(PbviSettings))

    def with_(self, **settings: Any) -> "CheckOptions":
        """A copy with flat settings replaced (``None`` keeps the current value), validated again."""
        unknown = sorted(set(settings) - set(self.setting_names()))
        if unknown:
            raise CheckError(f"unknown check setting(s) {', '.join(unknown)}; the settings are "
                             f"{', '.join(self.setting_names())}")
        pbvi_names = {f.name for f in dataclasses.fields(PbviSettings)}
        given = {k: v for k, v in settings.items() if v is not None}
        pbvi = {k: v for k, v in given.items() if k in pbvi_names}
        own = {k: v for k, v in given.items() if k not in pbvi_names}
        if pbvi:
            own["pbvi"] = dataclasses.replace(self.pbvi, **pbvi)
        return dataclasses.replace(self, **own) if own else self
