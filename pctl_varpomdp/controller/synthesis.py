"""Synthesis: the policy behind the checker's bracket, as a controller with its certificate.

:func:`synthesize` checks ``Pmax=?`` / ``Pmin=?`` of an until (``F``, ``U``; a ``P`` bound asks for
the optimum it compares) exactly as ``check`` does, with the same random stream, and keeps the
policy the checker found for the side that bounds the optimum from the inside (the lower bound of
``Pmax``, the upper bound of ``Pmin``):

* VAR models: the PBVI policy when its Clopper–Pearson limit is that bound, else the best blind
  sequence (one alpha vector per stage);
* discrete-observation POMDPs: a finite-state controller from the belief search's explored graph
  and plans, the controller whose value is the checker's plan-side bound where it uses one
  (:mod:`pctl_varpomdp.checking.discrete.fsc`, docs/controllers.md#finite-state-controllers);
* fully observable models: the step-indexed scheduler of value iteration for a bounded until, a
  memoryless optimal scheduler for an unbounded one (robust against nature on interval models).

:func:`_extract` is the one place that reads engine internals, so a new engine changes only it.
On a VAR model an unbounded until gets a controller of the horizon its policy side planned for; its
certificate then holds whatever is played after that horizon (docs/controllers.md#unbounded-until); a
discrete one has no horizon.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from pctl_varpomdp.checking import belief as bf, mdp, observable, pomdp, structure
from pctl_varpomdp.checking.bracket import Bracket
from pctl_varpomdp.checking.checker import property_streams, resolve_options
from pctl_varpomdp.checking.discrete_pomdp import search_until_discrete
from pctl_varpomdp.checking.options import CheckOptions
from pctl_varpomdp.checking.discrete.fsc import Fsc
from pctl_varpomdp.controller import evaluation
from pctl_varpomdp.controller.evaluation import model_sha256
from pctl_varpomdp.controller.format import ControllerError, ControllerSpec, SparseRows
from pctl_varpomdp.errors import CheckError
from pctl_varpomdp.model.io import validate_model
from pctl_varpomdp.serialise import json_safe, write_text



@dataclass(frozen=True, eq=False)
class SynthesisResult:
    """The controller and the bracket the checker prints for the property (as written)."""

    spec: ControllerSpec
    checker: Bracket
    checker_method: str
    notes: tuple[str, ...] = ()


# ------------------------------------------------------------------ the engines' policies
@dataclass(frozen=True, eq=False)
class _Found:
    """What :func:`_extract` returns: the checker's bracket and the policy behind its inner side."""

    bracket: Bracket
    method: str
    horizon: int                        # the controller's horizon
    source: str                         # pbvi | blind | plan | scheduler
    alphas: tuple[np.ndarray, ...] = ()
    vector_actions: tuple[np.ndarray, ...] = ()
    select: str = "max"
    table: np.ndarray | None = None
    filter_transitions: np.ndarray | SparseRows | None = None   # discrete: sparse
    decided: np.ndarray | None = None   # the filter's absorbing (yes and no) states
    statistics: dict | None = None      # the checker's own simulation of this policy (VAR PBVI)
    fsc: Fsc | None = None              # discrete: the finite-state controller
    notes: tuple[str, ...] = ()


def _checker_rng(options: CheckOptions) -> np.random.Generator:
    """The generator ``check`` gives the first P operator of a property (checker.property_streams)."""
    return np.random.default_rng(property_streams(options.seed, 1)[0].spawn(1)[0])


def _blind_alphas(T: np.ndarray, terminal: np.ndarray, actions) -> tuple[tuple, tuple]:
    """One vector per stage for a blind sequence: the suffix's value, its first action."""
    k = len(actions)
    v, alphas, acts = terminal.astype(float), [], []
    for t in range(1, k + 1):
        a = int(actions[k - t])
        v = T[a] @ v
        alphas.append(v[None, :].copy())
        acts.append(np.array([a]))
    return tuple(alphas), tuple(acts)


def _var(model, part, horizon, maximize, options) -> _Found:
    b = pomdp.bound_until_pomdp(model, part, horizon, maximize=maximize, options=options, rng=_checker_rng(options))
    k = b.horizon_used
    prefix = horizon is None or horizon > pomdp.MAX_PLANNING_HORIZON
    terminal = part.yes | part.maybe if (prefix and not maximize) else part.yes
    trans = bf.absorbing_transitions(model.transition_tensor, part.yes | part.no)
    stat = b.statistical
    inner_exact = b.bracket.lower_exact if maximize else b.bracket.upper_exact
    if stat is not None and not inner_exact:
        pol = stat.policy
        robust = stat.robust is not None and not stat.in_bracket
        stats = {"episodes": stat.robust.episodes if robust else stat.episodes,
                 "successes": stat.robust.successes if robust else stat.successes,
                 "bound": stat.bracket_bound, "robust": robust,
                 "scale": stat.robust.scale if robust else 1.0}
        return _Found(b.bracket, "pomdp-bounds", k, "pbvi", pol.alphas, pol.actions,
                      "max" if maximize else "min", filter_transitions=trans, decided=part.yes | part.no,
                      statistics=stats, notes=b.notes)
    if k == 0:
        raise CheckError("the property is decided before the first action (horizon 0 or no undecided "
                         "state): there is no controller to synthesise")
    alphas, acts = _blind_alphas(trans, terminal, b.blind.actions)
    exact = {"exact": True, "bound": b.blind.value,
             "method": "exact value of this blind action sequence" + (" (worst case over the intervals)"
                                                                       if model.is_interval else "")}
    return _Found(b.bracket, "pomdp-bounds", k, "blind", alphas, acts, "max" if maximize else "min",
                  filter_transitions=trans, decided=part.yes | part.no, statistics=exact, notes=b.notes)


def _discrete(model, part, horizon, maximize, options) -> _Found:
    """The checker's bracket (belief search) and the finite-state controller behind its inner side
    (:mod:`pctl_varpomdp.checking.discrete.fsc`, the one the checker evaluated when its bound is that
    controller's value: the explored belief graph with the graph policy's actions, the plans of its plan
    vectors at the frontier, the search's memoryless policy below them).  It acts for the until's k
    steps, or without a horizon for an unbounded until.  Its extraction gets ``EXTRACT_SHARE`` of the
    time limit (at least a second) after the search."""
    out, found = search_until_discrete(model, part, horizon, maximize=maximize, options=options)
    if found is None:
        raise CheckError("the property is decided before the first action (horizon 0 or no undecided "
                         "state): there is no controller to synthesise")
    deadline = time.monotonic() + max(1.0, EXTRACT_SHARE * options.time_limit)
    machine = found.controller(deadline)
    if machine is None:
        raise CheckError(f"no controller could be built within the extraction time ({EXTRACT_SHARE} of the "
                         "time limit): raise --time-limit")
    return _Found(out.bracket, "discrete-pomdp-bounds", 0 if horizon is None else int(horizon), "fsc",
                  fsc=machine, filter_transitions=_filter_rows(model, part.yes | part.no),
                  decided=part.yes | part.no, notes=out.notes)


def _filter_rows(model, decided: np.ndarray) -> SparseRows:
    """The discrete filter's transitions, sparse: decided states absorbing, a disabled pair a self-loop
    (so that every row is a distribution; the runtime never plays them), Storm's rounded rows
    (0.07692307692 for 1/13) normalised."""
    S, A = model.num_states, model.num_actions
    P = structure.stacked(model, "point").tocoo()
    loop = np.tile(decided, A) | ~np.asarray(model.enabled, bool).T.ravel()     # stacked row a*S + s
    keep = ~loop[P.row] & (P.data > 0)
    loops = np.flatnonzero(loop)
    M = sp.csr_array((np.concatenate([P.data[keep], np.ones(loops.size)]),
                      (np.concatenate([P.row[keep], loops]), np.concatenate([P.col[keep], loops % S]))),
                     shape=(A * S, S))
    M = sp.csr_array(sp.diags_array(1.0 / M.sum(axis=1)) @ M)
    return SparseRows((A, S, S), M.indptr.astype(np.int64), M.indices.astype(np.int64), M.data)


def _scheduler(model, part, horizon, maximize, options, policy_part) -> _Found:
    """Fully observable models: the checker's bracket on ``part`` and an optimal scheduler, robust against
    nature on interval models: step-indexed for a bounded until (value iteration on ``policy_part``: the
    checker's Prob0E / Prob1E classes presume its optimal scheduler), memoryless for an unbounded one."""
    optimum = "max" if maximize else "min"
    sv = observable.until_values(model, part, horizon, optimum)
    bracket, notes, _ = observable.at_b0(model, np.asarray(model.initial_belief, float), sv, horizon, optimum)
    nature = ("min" if maximize else "max") if model.is_interval else "point"
    if horizon is None:
        table = _memoryless(model, part, policy_part, sv, maximize, nature)
        return _Found(bracket, sv.method, 0, "scheduler", table=table, notes=notes)
    k = int(horizon)
    if k == 0:
        raise CheckError("the property is decided before the first action (horizon 0): there is no controller")
    values = mdp.bounded_until_sequence(model, policy_part, k, maximize=maximize, nature=nature)
    states = np.flatnonzero(policy_part.maybe)
    table = np.zeros((k, model.num_states), dtype=np.int64)
    table[:] = model.enabled.argmax(axis=1)       # decided states: any enabled action
    if states.size:
        block = mdp.row_block(model, states, nature)
        for t in range(1, k + 1):
            q = mdp.pair_values(block, values[t - 1], nature, maximize).reshape(states.size, -1)
            q = np.where(model.enabled[states], q, -np.inf if maximize else np.inf)
            table[k - t, states] = q.argmax(axis=1) if maximize else q.argmin(axis=1)
    return _Found(bracket, sv.method, k, "scheduler", table=table, notes=notes)


EXTRACT_SHARE = 0.25     # of the time limit, for building a discrete controller after the search
SHORT_TOLERANCE = 1e-9    # a certificate this far inside the checker's bound is the same bound up to rounding
GREEDY_TOLERANCE = 1e-9   # an action within this of the optimal value counts as optimal


def _memoryless(model, part, policy_part, sv, maximize: bool, nature: str) -> np.ndarray:
    """(S,) an optimal memoryless scheduler for an unbounded until from the checker's values ``sv`` (on its
    partition ``part``), choosing in every state undecided for every policy (``policy_part.maybe``).

    Minimum: any action greedy for the optimal values.  Maximum: greedy is not enough (an end component
    of optimal actions can keep the value from ever being collected), so among the optimal actions each
    state takes one with a successor in an earlier layer of the attractor of ``yes`` under them."""
    S, A = model.num_states, model.num_actions
    out = model.enabled.argmax(axis=1).astype(np.int64)
    states = np.flatnonzero(policy_part.maybe)
    if not states.size:
        return out
    v = np.where(part.yes, 1.0, np.where(part.no, 0.0, 0.5 * (sv.lower + sv.upper)))
    q = mdp.pair_values(mdp.row_block(model, states, nature), v, nature, maximize).reshape(states.size, A)
    q = np.where(model.enabled[states], q, -np.inf if maximize else np.inf)
    best = q.max(axis=1) if maximize else q.min(axis=1)
    optimal = np.abs(q - best[:, None]) <= GREEDY_TOLERANCE
    out[states] = np.argmax(optimal, axis=1)
    if not maximize:
        return out
    reached = policy_part.yes.copy()
    free = np.ones(states.size, dtype=bool)
    # successor pattern of every (maybe state, action) pair: a transition that may be positive
    rows = (np.arange(A)[None, :] * S + states[:, None]).ravel()
    indptr, take, cols = structure.select_rows(model, rows)
    data = structure.stacked(model, "upper" if model.is_interval else "point").data[take]
    rowid = np.repeat(np.arange(rows.size), np.diff(indptr))
    while free.any():
        hits = np.bincount(rowid, weights=(data > 0) & reached[cols], minlength=rows.size)
        hits = hits.reshape(states.size, A) > 0
        step = free[:, None] & optimal & hits
        newly = step.any(axis=1)
        if not newly.any():
            break
        out[states[newly]] = np.argmax(step[newly], axis=1)
        free &= ~newly
        reached[states[newly]] = True
    return out


def _extract(model, query, options) -> _Found:
    """The checker's bracket and the policy behind it: the one place that knows the engines."""
    part = evaluation.checker_partition(model, query)
    horizon, maximize = query.horizon, query.maximize
    if model.is_fully_observable:
        return _scheduler(model, part, horizon, maximize, options, evaluation.policy_partition(model, query))
    if model.is_discrete_pomdp:
        return _discrete(model, part, horizon, maximize, options)
    return _var(model, part, horizon, maximize, options)


# ------------------------------------------------------------------ assembling the controller
def _spec(model, prop_text: str, maximize: bool, found: _Found) -> ControllerSpec:
    obs = model.observations
    common = dict(property=prop_text, objective="max" if maximize else "min", horizon=found.horizon,
                  states=model.states, actions=model.actions, model_name=model.name or "",
                  model_sha256=model_sha256(model), initial_belief=np.asarray(model.initial_belief, float),
                  source=found.source)
    if model.is_fully_observable:
        memoryless = found.table.ndim == 1
        return ControllerSpec(kind="observable", table=None if memoryless else found.table,
                              memoryless=found.table if memoryless else None, **common)
    trans = found.filter_transitions
    policy = dict(transitions=trans if isinstance(trans, SparseRows) else np.asarray(trans, float), decided=np.asarray(found.decided, bool),
                  select=found.select,
                  alphas=tuple(np.asarray(a, float) for a in found.alphas),
                  vector_actions=tuple(np.asarray(v, np.int64) for v in found.vector_actions))
    if found.fsc is not None:
        m = found.fsc
        policy.update(fsc_actions=m.actions, fsc_edges=m.edges, fsc_fallback=m.fallback, fsc_initial=m.initial,
                      fsc_family=m.family, fsc_uniform=m.uniform)
    if model.is_discrete_pomdp:
        return ControllerSpec(kind="discrete", observation_names=obs.names, observation_matrix=obs.matrix,
                              enabled=np.asarray(model.enabled, bool), **policy, **common)
    return ControllerSpec(kind="var", lags=obs.lags, offsets=obs.offsets, covs=obs.covs,
                          initial_history=np.asarray(model.initial_history, float), **policy, **common)


def synthesize(model, prop, options: CheckOptions | None = None, *, constants=None, **settings) -> SynthesisResult:
    """The best controller the checker found for the optimum of ``prop`` (text or AST), certified.

    ``options`` / ``settings`` / ``constants`` as for :func:`pctl_varpomdp.check` (the same stream: the
    checker's bracket in the result is the one ``check`` prints); ``episodes`` also sets the Monte Carlo
    size of the certificate where it is statistical."""
    validate_model(model)
    opts = resolve_options(options, settings)
    query = evaluation.until_query(model, prop, require_optimum=True, constants=constants)
    found = _extract(model, query, opts)
    spec = _spec(model, query.text, query.maximize, found)
    cert = evaluation.certify(spec, model, query, opts, statistics=found.statistics)
    # the checker prints the property as written: a G / W / R is the complement of the until computed
    printed = found.bracket.complement() if query.negated else found.bracket
    checker = {"lower": printed.lower, "upper": printed.upper, "method": found.method}
    spec = replace(spec, certificate=replace(cert, checker=checker))
    notes = found.notes
    if query.comparison is not None:
        worst, safe = ("maximises", "Pmin=?") if query.maximize != query.negated else ("minimises", "Pmax=?")
        notes = notes + (f"{query.text}: the controller {worst} the probability, the worst case the verdict "
                         f"needs; for the controller that keeps it {'low' if safe == 'Pmin=?' else 'high'}, "
                         f"synthesise {safe} [ ... ]",)
    inner = found.bracket.lower if query.maximize else found.bracket.upper
    short = (inner - cert.bound) if query.maximize else (cert.bound - inner)
    if cert.exact and short > SHORT_TOLERANCE:
        notes = notes + (f"the controller's exact value {cert.bound:.6g} falls {short:.3g} short of the checker's "
                         f"{'lower' if query.maximize else 'upper'} bound {inner:.6g}: the checker's bound rests on "
                         "plans the controller could not take over (docs/controllers.md#finite-state-controllers)",)
    return SynthesisResult(spec, printed, found.method, notes)


def write_controller(spec: ControllerSpec, path) -> None:
    """Write a controller file (JSON, atomically); an unwritable path raises one message."""
    if spec.certificate is None:
        raise ControllerError("write_controller: the controller has no certificate; synthesise it first")
    write_text(path, json.dumps(json_safe(spec.to_json()), allow_nan=False), "--out")


__all__ = ["synthesize", "SynthesisResult", "write_controller", "model_sha256"]
