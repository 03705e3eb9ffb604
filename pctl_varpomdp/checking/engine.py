"""One interface for the engines of partially observable until formulas (docs/pomdp-engine.md).

``until_bracket(model, part, horizon, maximize=..., options=..., rng=...)`` returns an
:class:`EngineResult`. It runs the belief search of :mod:`.discrete_pomdp` on models with
discrete observations and the VAR engine of :mod:`.pomdp` on models with VAR observations,
with the same :class:`~.options.CheckOptions` and a child of the check's random stream. The
checker calls this one function for every such until, with no engine-specific branch.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from pctl_varpomdp.checking import pomdp
from pctl_varpomdp.checking.bracket import Bracket
from pctl_varpomdp.checking.options import CheckOptions
from pctl_varpomdp.checking.partition import Partition


@dataclass(frozen=True, eq=False)
class EngineResult:
    """A bracket of ``Pmax`` / ``Pmin`` of an until at b0, with what the result reports besides it.

    Fields:

    * ``method``: the result's method name.
    * ``notes``: lines for the user.
    * ``details``: the result's JSON details.
    * ``eps_B``, ``error_bound``, ``pbvi_value``, ``policy``: the VAR engine's statistical side;
      None when there is none.
    """

    bracket: Bracket
    method: str
    notes: tuple[str, ...] = ()
    details: Mapping[str, Any] = field(default_factory=dict)
    eps_B: float | None = None
    error_bound: float | None = None
    pbvi_value: float | None = None
    policy: Any = None


def _var(model, part, horizon, maximize, options, rng) -> EngineResult:
    b = pomdp.bound_until_pomdp(model, part, horizon, maximize=maximize, options=options, rng=rng)
    stat = b.statistical
    return EngineResult(b.bracket, "pomdp-bounds", b.notes,
                        {**pomdp.details(b, model), "bounded_horizon": b.horizon_used},
                        eps_B=None if stat is None else stat.eps_B,
                        error_bound=None if stat is None else stat.error_bound,
                        pbvi_value=None if stat is None else stat.pbvi_value,
                        policy=None if stat is None else stat.policy)


def _discrete(model, part, horizon, maximize, options, rng) -> EngineResult:
    from pctl_varpomdp.checking import discrete_pomdp  # import cycle: it returns this module's EngineResult

    return discrete_pomdp.bound_until_discrete(model, part, horizon, maximize=maximize, options=options, rng=rng)


def until_bracket(model, part: Partition, horizon: int | None, *, maximize: bool, options: CheckOptions,
                  rng: np.random.Generator) -> EngineResult:
    """The bracket of the until with partition ``part`` (Prob0/Prob1 done), within ``horizon``
    steps (None: unbounded), at the model's initial belief, over observation-based policies."""
    engine = _discrete if model.is_discrete_pomdp else _var
    return engine(model, part, horizon, maximize, options, rng)
