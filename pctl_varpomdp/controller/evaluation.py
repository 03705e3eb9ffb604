"""The certificate: the bracket of a controller's OWN value on a model (docs/controllers.md#certificate).

The world is the model (its until's decided states absorbing); the agent is the controller's
runtime code (:mod:`.runtime`'s batched filter and policy), fed the world's observations.  The
value ``P(phi1 U<=k phi2)`` of the controller is bracketed by:

* fully observable models: the exact finite-horizon recursion on the chain the controller's
  scheduler induces (robust over the intervals of an interval model: the minimum and the maximum
  over every model inside them), rounded outward;
* discrete-observation models: a finite-state controller's exact value on its product with the
  model (:mod:`pctl_varpomdp.checking.discrete.product`, the evaluation the checker's plan-side bound
  uses: reachability for an unbounded until, the forward recursion for ``U<=k``);
  a version 1 alpha-vector controller's exact forward recursion on the product of its belief nodes
  with the model's states (beliefs merged when equal); both rounded outward; beyond
  ``FSC_PAIRS * MAX_NODES`` product nodes (alpha: ``MAX_NODES`` per stage) Monte Carlo episodes;
* VAR models: N Monte Carlo episodes of the runtime on the model and the one-sided
  Clopper–Pearson limit at ``1 - delta`` on the side the controller was synthesised for (on
  interval models the coupling of every model inside the intervals, :mod:`~pctl_varpomdp.checking.
  robust_policy`); the other side is the exact fully observable bound of the model, which no
  observation-based policy can pass.

The world starts from ``check``'s initial condition (``--initial``: the model's b0, a stated one, or
every b0 of a confidence set, :func:`_over_the_set`); the controller's filter from its own b0, as
deployed.  Mass entering the until's yes / no is decided there, whatever the controller does next.

A controller of horizon k on an until with a longer (or no) step bound plays k steps and stops:
the bracket is then [P(yes within k), P(yes within k) + P(undecided at k)], whatever comes after.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from pctl_varpomdp.checking import belief as bf, blind, checker, mdp, observable, pomdp, propositional, structure
from pctl_varpomdp.checking.bracket import Bracket, bracket_check_delta, gamma, outward, rounding_error, verdict_and_delta
from pctl_varpomdp.checking.checker import resolve_options
from pctl_varpomdp.checking.discrete.fsc import Fsc
from pctl_varpomdp.checking.discrete.product import fsc_values
from pctl_varpomdp.checking.initial import ROBUST, InitialCondition, extreme, resolve as resolve_initial
from pctl_varpomdp.checking.evaluation import clopper_pearson_lower, clopper_pearson_upper, DEFAULT_CHUNK
from pctl_varpomdp.checking.observable import state_error
from pctl_varpomdp.checking.options import CheckOptions
from pctl_varpomdp.checking.partition import Partition, prob1_min, until_partition
from pctl_varpomdp.checking.result import CheckResult
from pctl_varpomdp.checking.robust_policy import coupled_policy_bound
from pctl_varpomdp.controller import product
from pctl_varpomdp.controller.format import Certificate, ControllerError, ControllerSpec
from pctl_varpomdp.controller.runtime import AlphaPolicy, DiscreteFilter, predict, VarFilter
from pctl_varpomdp.errors import CheckError, PctlVarpomdpError
from pctl_varpomdp.logic import ast, constant_values, resolve
from pctl_varpomdp.model.io import model_to_dict, validate_model
from pctl_varpomdp.model.transforms import point_model

MAX_NODES = 50_000          # belief nodes of one stage of the exact discrete product
PRODUCT_BYTES = 400 << 20   # ... and the memory their beliefs and world weights may take
FSC_PAIRS = 10              # product nodes of an FSC at most, in MAX_NODES (beyond: runtime episodes)
FSC_EPISODE_STEPS = 1000    # steps of a runtime episode of an FSC without a horizon (beyond the exact product)


def model_sha256(model) -> str:
    """Content hash of a model: SHA-256 of its canonical JSON form."""
    text = json.dumps(model_to_dict(model), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


# ------------------------------------------------------------------ the query
@dataclass(frozen=True)
class UntilQuery:
    """A top-level ``P`` operator on an until: ``value = negated ? 1 - P(until) : P(until)``."""

    text: str
    left: Any
    right: Any
    horizon: int | None
    maximize: bool | None      # the optimum of the until (None: ``P=?``, a fixed controller's value)
    negated: bool
    comparison: str | None
    threshold: float | None


def until_query(model, prop, *, require_optimum: bool, constants=None) -> UntilQuery:
    """Parse ``prop`` (text or AST; ``constants`` as for ``check``) into the until it asks about."""
    formula = resolve(checker.formula_and_name(prop)[0], checker.given_constants(constants))
    if not isinstance(formula, (ast.ProbQuery, ast.ProbBound)):
        raise CheckError(f"{formula}: a controller needs one P operator at the top level, e.g. "
                         "'Pmin=? [ F<=10 \"off_lane\" ]'")
    red = checker.reduce_path(formula.path)
    if red.kind != "until":
        raise CheckError(f"{formula}: X is decided by the first action alone; a controller needs an until "
                         "(F, U, G, W or R)")
    if isinstance(formula, ast.ProbQuery):
        optimum, comparison, p = formula.optimum, None, None
        if optimum is None and require_optimum:
            raise CheckError(f"{formula}: say which optimum to synthesise for: Pmax=? (e.g. of a goal) or "
                             "Pmin=? (e.g. of a bad event)")
    else:
        comparison, p = formula.comparison, checker.threshold_of(formula)
        optimum = checker.optimum_of_bound(comparison)
    maximize = None if optimum is None else (optimum == "max") != red.negated
    return UntilQuery(str(formula), red.left, red.right, red.horizon, maximize, red.negated, comparison, p)


def _sat(model, formula) -> np.ndarray:
    return propositional.sat(model, formula)


def checker_partition(model, query: UntilQuery) -> Partition:
    """The partition ``check`` uses for the optimum of ``query``."""
    return until_partition(model, _sat(model, query.left), _sat(model, query.right), query.horizon,
                           maximize=bool(query.maximize))


def policy_partition(model, query: UntilQuery) -> Partition:
    """A partition valid for EVERY policy: Prob0A (no policy reaches yes) and, for an unbounded until on
    a point model, Prob1A (every policy reaches yes almost surely)."""
    part = until_partition(model, _sat(model, query.left), _sat(model, query.right), query.horizon,
                           maximize=True, prob1=False)
    if query.horizon is None and not model.is_interval:
        part = Partition.make(part.yes | prob1_min(model, part.yes, part.maybe), part.no)
    return part


# ------------------------------------------------------------------ agents (the runtime, batched)
class _Agent:
    """The controller's runtime for N episodes at once (the protocol of checking.robust_policy.Agent)."""

    def __init__(self, spec: ControllerSpec):
        self.spec, self.horizon = spec, spec.horizon
        self.policy = AlphaPolicy(spec)
        self.filter = VarFilter(spec) if spec.kind == "var" else DiscreteFilter(spec)

    def start(self, episodes: int, history: np.ndarray | None = None):
        b = np.broadcast_to(self.spec.initial_belief, (episodes, self.spec.num_states)).copy()
        if self.spec.kind != "var":
            return b, None
        h = self.spec.initial_history if history is None else history
        return b, np.broadcast_to(h, (episodes,) + h.shape).copy()

    def act(self, state, step: int) -> np.ndarray:
        """state: (beliefs (N, S), VAR histories (N, r, n) | discrete last observations (N,))."""
        avail = self.filter.available(state[0], state[1]) if self.spec.kind == "discrete" else None
        return self.policy.act(state[0], self.horizon - step, avail)

    def update(self, state, actions, obs):
        if self.spec.kind == "discrete":
            return self.filter.update(state[0], actions, obs)
        return self.filter.update(state[0], actions, obs, state[1])


# ------------------------------------------------------------------ compatibility
def require_compatible(spec: ControllerSpec, model) -> None:
    """Raise when ``model`` is not a world this controller can run in (names, kinds, dimensions)."""
    kind = "observable" if model.is_fully_observable else ("discrete" if model.is_discrete_pomdp else "var")
    if kind != spec.kind:
        raise ControllerError(f"the controller is for a {spec.kind} model, the model is {kind}")
    if tuple(model.states) != spec.states or tuple(model.actions) != spec.actions:
        raise ControllerError("the model's states and actions differ from the controller's (same names in the "
                              f"same order needed): model {list(model.states)[:6]} / {list(model.actions)[:6]}, "
                              f"controller {list(spec.states)[:6]} / {list(spec.actions)[:6]}")
    if kind == "var" and (model.observations.dim != spec.offsets.shape[1]):
        raise ControllerError(f"the model's observations have {model.observations.dim} dimensions, the "
                              f"controller's {spec.offsets.shape[1]}")
    if kind == "discrete" and tuple(model.observations.names) != spec.observation_names:
        raise ControllerError("the model's observation names differ from the controller's")
    if kind == "discrete" and model.is_interval:
        raise CheckError("interval models with discrete observations are not supported (the checker does not "
                         "check them either); certify on the point model (pctl_varpomdp.model.point_model)")


# ------------------------------------------------------------------ exact values
def _steps(spec: ControllerSpec, horizon: int | None) -> tuple[int | None, bool]:
    """Steps the controller plays for this until (None: an FSC without a horizon on an unbounded one),
    and whether the until goes on after them."""
    if spec.memoryless is not None:        # no horizon of its own: it plays as long as the until asks
        return (0 if horizon is None else int(horizon)), False
    if spec.fsc_actions is not None and spec.horizon == 0:
        return (None if horizon is None else int(horizon)), False
    if horizon is None:
        return spec.horizon, True
    return min(spec.horizon, int(horizon)), int(horizon) > spec.horizon


def _scheduler_values(spec: ControllerSpec, model, part: Partition, steps: int, open_ended: bool
                      ) -> tuple[float, float]:
    """Exact [lower, upper] at b0 of the table policy's until value (robust on interval models)."""
    b0 = np.asarray(model.initial_belief, float)
    states = np.flatnonzero(part.maybe)
    natures = ("min", "max") if model.is_interval else ("point",)

    def value(init: np.ndarray, nature: str) -> float:
        v = init.astype(float)
        if states.size:
            block = mdp.row_block(model, states, nature)
            for t in range(1, steps + 1):
                q = mdp.pair_values(block, v, nature, True).reshape(states.size, model.num_actions)
                v = v.copy()
                v[states] = q[np.arange(states.size), spec.table[spec.horizon - t, states]]
        return float(b0 @ v)

    lo = min(value(part.yes, n) for n in natures)
    hi = max(value(part.yes | part.maybe if open_ended else part.yes, n) for n in natures)
    return outward(lo, hi, state_error(model, steps) + gamma(model.num_states + 1))


def _memoryless_values(spec: ControllerSpec, model, part: Partition, horizon: int | None
                       ) -> tuple[float, float, str]:
    """Exact [lower, upper] of a memoryless scheduler: the checker's own fully observable engine on the
    chain it induces (one action per state; interval iteration for an unbounded until; robust over the
    intervals of an interval model)."""
    S = model.num_states
    indptr, take, cols = structure.select_rows(model, spec.memoryless * S + np.arange(S))

    def rows(which: str) -> tuple:
        data = structure.stacked(model, which).data[take]
        return (sp.csr_array((data, cols, indptr), shape=(S, S)),)

    chain = dataclasses.replace(model, actions=("controller",), transitions=rows("point"), enabled=None,
                                transitions_lower=rows("lower") if model.is_interval else None,
                                transitions_upper=rows("upper") if model.is_interval else None,
                                name=f"{model.name}|controller")
    sv = observable.until_values(chain, part, horizon, "max")
    br, _, _ = observable.at_b0(chain, np.asarray(model.initial_belief, float), sv, horizon, "max")
    return br.lower, br.upper, f"{sv.method} on the chain the memoryless scheduler induces"


def _open_loop_values(spec: ControllerSpec, model, part: Partition, steps: int, open_ended: bool
                      ) -> tuple[float, float]:
    """Exact [lower, upper] of a controller with one vector per stage (it plays a fixed sequence)."""
    seq = [int(spec.vector_actions[spec.horizon - 1 - d][0]) for d in range(steps)]
    lo_n, hi_n = ("min", "max") if model.is_interval else ("point", "point")
    lo = blind.evaluate_sequence(model, part, seq, nature=lo_n)
    if open_ended:  # 1 - P(no within the steps): no is absorbing, undecided mass may still reach yes
        swapped = Partition(yes=part.no, no=part.yes, maybe=part.maybe)
        hi = 1.0 - blind.evaluate_sequence(model, swapped, seq, nature=lo_n)
    else:
        hi = blind.evaluate_sequence(model, part, seq, nature=hi_n)
    return outward(lo, hi, state_error(model, steps) + gamma(model.num_states + 1))


def _product_values(spec: ControllerSpec, model, part: Partition, steps: int
                    ) -> tuple[float, float, float] | None:
    """Exact (P(yes), P(no), P(undecided)) after ``steps`` on the paths the controller follows (the rest:
    observations its filter calls impossible away from a decided state, disabled actions on a world
    other than its model): the forward recursion on (belief node, last observation, world state), by
    the runtime's rules (:meth:`.runtime.Controller.observe`); world mass entering the query's yes / no
    is frozen there, as the until is decided whatever the controller does next.  None when a stage
    needs more than ``MAX_NODES`` nodes or ``PRODUCT_BYTES`` of them."""
    agent = _Agent(spec)
    T = tuple(sp.csr_array(m) for m in model.transitions)     # (S, S) per action, sparse
    O = model.observations.matrix
    S, Z = O.shape
    cap = int(min(MAX_NODES, PRODUCT_BYTES // (16 * S)))
    frozen = np.zeros(2)                     # world mass decided (yes, no) so far

    def freeze(W):
        frozen[:] += W[:, part.yes].sum(), W[:, part.no].sum()
        W[:, part.yes | part.no] = 0.0
        return W

    B = np.asarray(spec.initial_belief, float)[None, :]
    W = freeze(np.asarray(model.initial_belief, float)[None, :].copy())
    B, W, seen = _split(agent.filter, None, B, W, O, np.zeros(1, bool), cap)
    for step in range(steps):
        if B is None:
            return None
        acts = agent.act((B, seen), step)
        settled = _settled(spec, B)
        pred = predict(B, agent.filter.T, acts)
        pred[settled] = B[settled]           # the runtime keeps a decided belief as it is
        W = freeze(predict(W, T, acts))
        B, W, seen = _split(agent.filter, spec.decided, pred, W, O, settled, cap)
    if B is None:
        return None
    return float(frozen[0]), float(frozen[1]), float(W[:, part.maybe].sum())


def _settled(spec: ControllerSpec, B: np.ndarray) -> np.ndarray:
    """(N,) beliefs the runtime calls decided (``Controller.decided``): it ignores observations there."""
    if spec.decided is None:
        return np.zeros(B.shape[0], bool)
    return B[:, ~spec.decided].sum(axis=1) <= 1e-12


def _posterior(filt: DiscreteFilter, decided, pred: np.ndarray, z: np.ndarray, settled: np.ndarray):
    """The runtime's next beliefs (N, S) after predicted beliefs ``pred`` and observations z (N,), and
    (N,) whether the runtime goes on (False: it refuses an observation its model deems impossible).
    A decided belief stays; an impossible observation with predicted mass on decided states moves the
    belief onto them (only the world beyond that point explains it)."""
    post, prob = filt.condition(pred, z)
    post[settled] = pred[settled]
    ok = settled | (prob > 0)
    if decided is not None:
        onto = pred * decided
        rescue = ~ok & (onto.sum(axis=1) > 0)
        post[rescue] = onto[rescue] / onto[rescue].sum(axis=1, keepdims=True)
        ok |= rescue
    return post, ok


def _split(filt: DiscreteFilter, decided, pred: np.ndarray, world: np.ndarray, O: np.ndarray,
           settled: np.ndarray, cap: int):
    """Condition every node's predicted belief (N, S) and world mass (N, S) on every observation the
    world can show, by :func:`_posterior` (pairs the runtime refuses are dropped: the controller stops
    there): the merged next nodes (B, W, last observation), or (None, None, None) beyond ``cap``."""
    S = O.shape[0]
    node, z = np.nonzero(world @ O > 0)                # (node, z) pairs the world can produce
    chunk = max(1, cap)
    Bs, Ws, Zs = [], [], []
    for lo in range(0, node.size, chunk):
        n, zz = node[lo:lo + chunk], z[lo:lo + chunk]
        b, ok = _posterior(filt, decided, pred[n], zz, settled[n])
        Bm, Wm, Zm = _merge(b[ok], world[n[ok]] * O[:, zz[ok]].T, zz[ok])
        Bs.append(Bm)
        Ws.append(Wm)
        Zs.append(Zm)
        if sum(x.shape[0] for x in Bs) > 2 * cap:     # merge what we have before going on
            Bm, Wm, Zm = _merge(np.concatenate(Bs), np.concatenate(Ws), np.concatenate(Zs))
            Bs, Ws, Zs = [Bm], [Wm], [Zm]
            if Bm.shape[0] > cap:
                return None, None, None
    if not Bs:
        return np.empty((0, S)), np.empty((0, S)), np.empty(0, np.int64)
    B, W, Zn = _merge(np.concatenate(Bs), np.concatenate(Ws), np.concatenate(Zs))
    return (None, None, None) if B.shape[0] > cap else (B, W, Zn)


def _merge(B: np.ndarray, W: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Merge nodes of equal belief and last observation (the controller's future depends on these only:
    the observation restricts its next action to the ones it enables), summing weights.  Only bit-equal
    beliefs merge: two that agree to 12 decimals can still make the controller act differently."""
    if B.shape[0] <= 1:
        return B, W, z
    key = np.column_stack([B, z])
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    order = np.argsort(inverse, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(inverse[order]) > 0])
    return B[first], np.add.reduceat(W[order], starts, axis=0), z[first]


# ------------------------------------------------------------------ Monte Carlo
def _simulate(rng: np.random.Generator, spec: ControllerSpec, model, part: Partition, steps: int,
              episodes: int) -> tuple[int, int, int]:
    """Runtime episodes on the (point) model: counts of (ending in yes, ending undecided, stopped while
    undecided by an observation the controller's runtime refuses or an action the world does not enable)."""
    if spec.fsc_actions is not None:
        return product.simulate_fsc(rng, spec, model, part, steps, episodes)
    agent = _Agent(spec)
    S = model.num_states
    stacked = product.absorbing_stacked(model, part.yes | part.no)
    mover = product.RowSampler(stacked)
    empty = np.diff(stacked.indptr) == 0          # (A*S,) pairs the world does not enable
    b0 = np.asarray(model.initial_belief, float)
    discrete = spec.kind == "discrete"
    see = product.RowSampler(model.observations.probs) if discrete else None
    yes = maybe = lost = 0
    for lo in range(0, episodes, DEFAULT_CHUNK):
        n = min(DEFAULT_CHUNK, episodes - lo)
        states = bf.sample_categorical(rng, np.broadcast_to(np.cumsum(b0), (n, b0.size)))
        stopped = np.zeros(n, dtype=bool)        # the runtime stopped while the until was undecided
        if discrete:
            z = see(rng, states)
            B, prob = agent.filter.condition(np.broadcast_to(spec.initial_belief, (n, b0.size)), z)
            state, stopped = (np.where(prob[:, None] > 0, B, spec.initial_belief), z), (prob <= 0) & part.maybe[states]
        else:
            history = np.broadcast_to(model.initial_history, (n,) + model.initial_history.shape).copy()
            # the robot resets with the world's history when it has the controller's shape
            same = model.initial_history.shape == spec.initial_history.shape
            state = agent.start(n, model.initial_history if same else None)
        for step in range(steps):
            acts = agent.act(state, step)
            if discrete:
                stopped |= empty[acts * S + states]         # disabled in the world (absorbing rows never are)
                moved = mover(rng, np.where(stopped, 0, acts * S + states))
                states = np.where(stopped, states, moved)
                z = see(rng, states)
                settled = _settled(spec, state[0])
                pred = predict(state[0], agent.filter.T, acts)
                B, ok = _posterior(agent.filter, spec.decided, pred, z, settled)
                stopped |= ~ok & part.maybe[states]
                state = (np.where(ok[:, None], B, state[0]), z)
            else:
                states = mover(rng, acts * S + states)
                obs = bf.sample_observations(rng, model.observations, states, history)
                state = agent.update(state, acts, obs)
                history = bf.shift_history(history, obs)
        yes += int(np.count_nonzero(part.yes[states] & ~stopped))
        maybe += int(np.count_nonzero(part.maybe[states] & ~stopped))
        lost += int(np.count_nonzero(stopped))
    return yes, maybe, lost


def runtime_successes(rng: np.random.Generator, spec: ControllerSpec, model, query: UntilQuery, episodes: int
                      ) -> int:
    """Episodes (of ``episodes``) of the runtime on the point model in which the property holds (an
    unbounded or longer until (for an FSC without a horizon: after ``FSC_EPISODE_STEPS`` steps) counts an episode undecided at the controller's horizon as a success for a
    ``Pmin`` controller, as its certificate does)."""
    part = policy_partition(model, query)
    steps, open_ended = _steps(spec, query.horizon)
    if steps is None:         # an FSC without a horizon: episodes of FSC_EPISODE_STEPS steps
        steps, open_ended = FSC_EPISODE_STEPS, True
    yes, undecided, lost = _simulate(rng, spec, _point(model), part, steps, episodes)
    count = yes if spec.objective == "max" else yes + lost + (undecided if open_ended else 0)
    return episodes - count if query.negated else count


def _point(model):
    return point_model(model) if model.is_interval else model


def _relaxation(model, part: Partition, horizon: int | None, maximize: bool) -> float:
    """The exact fully observable bound at b0 (upper for max, lower for min) of every policy's value."""
    return pomdp.relaxation_side(model, part, horizon, maximize=maximize).value


def _conditions(spec: ControllerSpec, model, stated: bool = False) -> tuple[str, ...]:
    out = []
    if stated:
        out.append("the world starts from the initial belief --initial gives; the controller's filter from its "
                   "own b0, as the deployed runtime does (its reset takes no belief)")
    if model.is_interval:
        out.append(f"the model's transition intervals hold (probability >= 1 - model_delta = "
                   f"{1 - float(model.delta or 0):.6g})")
        out.append("the segmentation the model was learned from (modes taken as given)")
    if spec.kind == "var":
        out.append("the initial belief b0 and history h0 of the model (b0 is an estimate for learned models)")
        out.append("the observation model (AR coefficients and noise) is the world's, as the certificate's "
                   "episodes assume")
    if spec.kind == "discrete":
        out.append("the initial observation is drawn from the model's observation function at b0")
    return tuple(out)


def _fsc(spec: ControllerSpec) -> Fsc:
    """The file's finite-state controller as the checker's value type."""
    return Fsc(spec.fsc_actions, spec.fsc_uniform, spec.fsc_edges, spec.fsc_family, spec.fsc_fallback,
               spec.fsc_initial)


def certify(spec: ControllerSpec, model, query: UntilQuery, options: CheckOptions | None = None, *,
            statistics: dict | None = None, rng: np.random.Generator | None = None,
            initial: InitialCondition | None = None) -> Certificate:
    """The bracket of ``spec``'s value of ``query`` on ``model`` (see the module doc).

    ``statistics``: the checker's own Monte Carlo run of this very policy (synthesis) instead of a new
    one; ``rng`` defaults to an independent child of ``SeedSequence(seed)``; ``initial``: the world's
    initial condition (:func:`controller_initial`; default the model's b0)."""
    opts = options or CheckOptions()
    require_compatible(spec, model)
    sha = model_sha256(model)
    stated = initial is not None and initial.kind == "stated"
    if stated:   # the world starts there; the controller's filter from its own prior, as deployed
        model = dataclasses.replace(model, initial_belief=initial.b0)
    part = policy_partition(model, query)
    steps, open_ended = _steps(spec, query.horizon)
    delta = opts.delta
    model_delta = float(model.delta) if model.is_interval and model.delta is not None else 0.0
    side = "lower" if spec.objective == "max" else "upper"
    episodes = successes = 0
    value = None
    notes: list[str] = []
    if open_ended:
        notes.append(f"the controller plays {steps} steps: the bracket holds whatever is played after them")
    if spec.memoryless is not None:
        lo, hi, method = _memoryless_values(spec, model, part, query.horizon)
        exact = True
    elif spec.fsc_actions is not None and (fsc := fsc_values(_fsc(spec), model, part, steps, open_ended,
                                                             FSC_PAIRS * MAX_NODES)) is not None:
        lo, hi, value, method = fsc
        exact = True
    elif spec.kind == "var" and all(a.shape[0] == 1 for a in spec.alphas):
        lo, hi = _open_loop_values(spec, model, part, steps, open_ended)
        exact, method = True, "exact value of the controller's open-loop action sequence" + (
            " (robust over the intervals)" if model.is_interval else "")
    elif spec.kind == "observable":
        lo, hi = _scheduler_values(spec, model, part, steps, open_ended)
        exact, method = True, "exact finite-horizon recursion on the controlled chain" + (
            " (robust over the intervals)" if model.is_interval else "")
    else:
        if steps is None:      # an FSC without a horizon, beyond the exact product: episodes of this many steps
            steps, open_ended = FSC_EPISODE_STEPS, True
            notes.append(f"the product is too large for the exact value: {steps}-step runtime episodes; the "
                         "bracket holds whatever is played after them")
        nodes = None if spec.kind != "discrete" or spec.fsc_actions is not None else \
            _product_values(spec, model, part, steps)
        if nodes is not None:
            p_yes, p_no, p_maybe = nodes
            lost = max(0.0, 1.0 - p_yes - p_no - p_maybe)
            err = rounding_error(steps + 2, model.num_states * model.observations.num_observations + 2)
            # undecided mass may still go either way after the horizon; lost mass counts against the controller
            lo, hi = outward(p_yes, 1.0 - p_no if open_ended else 1.0 - p_no - p_maybe, err)
            exact, method, value = True, "exact forward recursion on the product of belief nodes and states", p_yes
            if lost > 1e-12:
                notes.append(f"with probability {lost:.6g} the controller meets an observation its model deems "
                             "impossible (or plays an action the world does not enable); counted against it")
        else:
            lo, hi, episodes, successes, method, exact = _statistical(spec, model, part, query, steps, open_ended,
                                                                      opts, statistics, rng)
    check_delta = 0.0 if exact else delta
    runtime = 0
    if spec.kind == "var" and opts.episodes:
        # the deployed code itself, on the point model: its rate, an estimate beside the bound
        sim_rng = np.random.default_rng(np.random.SeedSequence(opts.seed).spawn(3)[2])
        runtime = runtime_successes(sim_rng, spec, model, query, opts.episodes)
    if query.negated:
        lo, hi, side = 1.0 - hi, 1.0 - lo, "upper" if side == "lower" else "lower"
        value = None if value is None else 1.0 - value
        successes = episodes - successes if episodes else 0
    return Certificate(property=query.text, model_sha256=sha, lower=float(lo), upper=float(hi),
                       bound_side=side, exact=exact, method=method, confidence=1.0 - model_delta - check_delta,
                       check_delta=check_delta, model_delta=model_delta, episodes=episodes, successes=successes,
                       value=None if value is None else float(np.clip(value, lo, hi)),   # no 1 + 2e-16
                       conditional_on=_conditions(spec, model, stated), notes=tuple(notes),
                       runtime_episodes=opts.episodes if spec.kind == "var" else 0, runtime_successes=runtime)


def _statistical(spec, model, part, query, steps, open_ended, opts, statistics, rng):
    """Monte Carlo side on the controller's objective, exact fully observable side opposite it."""
    maximize = spec.objective == "max"
    outer = _relaxation(model, part, query.horizon, maximize)
    delta = opts.delta
    if statistics is not None and statistics.get("exact"):
        lo, hi = (statistics["bound"], outer) if maximize else (outer, statistics["bound"])
        method = statistics["method"] + "; exact fully observable bound on the other side"
        return min(lo, hi), max(lo, hi), 0, 0, method, True
    if statistics is not None:
        episodes, successes, bound = statistics["episodes"], statistics["successes"], statistics["bound"]
        method = "the checker's Monte Carlo run of this policy"
        if statistics["robust"]:
            method += (" on the coupling of every model inside the intervals (successes count Bernoulli draws "
                       f"of the episode values scaled by c = {statistics['scale']:.3g})")
        elif model.is_interval:   # interval_policy="point": the checker's bracket is the point model's too
            method += (" on the point model only (interval_policy='point'), not on every model inside the "
                       "intervals")
    else:
        rng = rng if rng is not None else np.random.default_rng(np.random.SeedSequence(opts.seed).spawn(2)[1])
        episodes = opts.episodes
        if model.is_interval:
            bound, successes, scale = _robust(rng, spec, model, part, steps, open_ended, maximize, episodes, delta)
            method = ("Monte Carlo of the runtime on the coupling of every model inside the intervals (successes "
                      f"count Bernoulli draws of the episode values scaled by c = {scale:.3g})")
        else:
            yes, undecided, lost = _simulate(rng, spec, model, part, steps, episodes)
            successes = yes if maximize else yes + lost + (undecided if open_ended else 0)
            cp = clopper_pearson_lower if maximize else clopper_pearson_upper
            bound = float(cp(successes, episodes, delta))
            method = "Monte Carlo of the runtime"
        bound = outward(bound, bound, 8 * 2.0 ** -53)[0 if maximize else 1]
    method += f", Clopper-Pearson at 1 - {delta:g}; exact fully observable bound on the other side"
    if maximize:
        lo, hi = min(bound, outer), outer
    else:
        lo, hi = outer, max(bound, outer)
    return lo, hi, int(episodes), int(successes), method, False


def _robust(rng, spec, model, part, steps, open_ended, maximize, episodes, delta) -> tuple[float, int, float]:
    trunc = _Truncated(_Agent(spec), steps)
    lower = np.stack([m.toarray() for m in model.transitions_lower])
    success = part.yes | part.maybe if (open_ended and not maximize) else part.yes
    rb = coupled_policy_bound(rng, lower, np.asarray(spec.transitions), model.observations,
                              np.asarray(model.initial_belief, float), model.initial_history, trunc, success,
                              part.yes | part.no, maximize=maximize, episodes=episodes, delta=delta, agent=trunc)
    return rb.bound, rb.successes, rb.scale


class _Truncated:
    """An agent that plays only the first ``steps`` of its horizon (an until shorter than the controller)."""

    def __init__(self, agent: _Agent, steps: int):
        self.agent, self.horizon = agent, steps

    def start(self, episodes: int):
        return self.agent.start(episodes)

    def act(self, state, step: int):
        return self.agent.act(state, step)

    def update(self, state, actions, obs):
        return self.agent.update(state, actions, obs)


# ------------------------------------------------------------------ check --controller
def controller_initial(model, opts: CheckOptions) -> InitialCondition:
    """The initial condition ``opts.initial`` asks for (:func:`checking.initial.resolve`)."""
    return resolve_initial(model, opts.initial)


def _over_the_set(spec: ControllerSpec, model, query: UntilQuery, opts: CheckOptions,
                  cond: InitialCondition) -> Certificate:
    """The certificate for every b0 of the confidence set of ``cond``: the value is linear in the world's
    b0 (the filter starts from its own prior whatever the world does), so it is certified with the world
    started in each of the K states of the set's support (statistical sides at delta / K each, so all K
    hold together; independent streams) and each side is its extreme over the set; estimate: the
    per-state estimates at the model's b0."""
    support = np.flatnonzero(cond.upper > 0)
    per_opts = opts.with_(confidence=1.0 - opts.delta / support.size)
    streams = np.random.SeedSequence(opts.seed).spawn(2)[1].spawn(support.size)
    eye = np.eye(model.num_states)
    certs = [certify(spec, model, query, per_opts, rng=np.random.default_rng(stream),
                     initial=InitialCondition(eye[s], "stated", "")) for s, stream in zip(support, streams)]
    lo, hi, est = (np.zeros(model.num_states) for _ in range(3))
    lo[support] = [c.lower for c in certs]
    hi[support] = [c.upper for c in certs]
    est[support] = [c.value if c.value is not None else (c.rate if c.rate is not None else c.bound) for c in certs]
    lower, upper = extreme(cond, lo, best=False), extreme(cond, hi, best=True)
    first = certs[0]
    check_delta = float(sum(c.check_delta for c in certs))
    return dataclasses.replace(
        first, lower=lower, upper=upper, value=float(np.clip(cond.b0 @ est, lower, upper)),
        exact=all(c.exact for c in certs), check_delta=check_delta,
        confidence=1.0 - first.model_delta - check_delta, episodes=sum(c.episodes for c in certs),
        successes=sum(c.successes for c in certs), runtime_episodes=sum(c.runtime_episodes for c in certs),
        runtime_successes=sum(c.runtime_successes for c in certs),
        method=f"{first.method}; per initial state of the set's support ({support.size}), each side at the "
               "set's worst b0", notes=tuple(dict.fromkeys(n for c in certs for n in c.notes)))


def check_controller(model, spec: ControllerSpec, prop, options: CheckOptions | None = None, *,
                     name: str | None = None, label: str = "", **settings):
    """The value of ``spec`` on ``model`` for ``prop``, reported as a CheckResult (``method`` names the
    controller; ``quantity`` is "controller"); ``options`` / ``settings`` as for ``check``."""
    start = time.perf_counter()
    validate_model(model)
    opts = resolve_options(options, settings)
    cond = controller_initial(model, opts)
    query = until_query(model, prop, require_optimum=False)
    cert = _over_the_set(spec, model, query, opts, cond) if cond.kind == ROBUST else \
        certify(spec, model, query, opts, initial=cond)
    est = cert.value if cert.value is not None else (cert.rate if cert.rate is not None else cert.bound)
    est = min(max(est, cert.lower), cert.upper)
    br = Bracket(cert.lower, cert.upper, est, lower_exact=cert.exact or cert.bound_side == "upper",
                 upper_exact=cert.exact or cert.bound_side == "lower", check_delta=cert.check_delta)
    verdict, check_delta = verdict_and_delta(query.comparison, query.threshold, br)
    bracket_delta = bracket_check_delta(br)
    same = cert.model_sha256 == spec.model_sha256
    notes = cert.notes + ((f"the model is the one the controller was synthesised on (sha256 {spec.model_sha256[:12]})",)
                          if same else (f"the model (sha256 {cert.model_sha256[:12]}) is not the one the controller "
                                        f"was synthesised on ({spec.model_sha256[:12]}): re-certified here",))
    notes += () if cond.from_model else (cond.text,)
    return CheckResult(name=name, formula=query.text, verdict=verdict, estimate=est, lower=cert.lower,
                       upper=cert.upper, confidence=max(0.0, 1.0 - cert.model_delta - cond.delta - check_delta),
                       bracket_confidence=max(0.0, 1.0 - cert.model_delta - cond.delta - bracket_delta),
                       horizon=query.horizon, quantity="controller",
                       method=f"controller{' ' + label if label else ''} ({spec.source}, {spec.kind}): {cert.method}",
                       notes=notes, details={"certificate": cert.to_json(), "model_delta": cert.model_delta,
                                                  "check_delta": check_delta, "bracket_delta": bracket_delta,
                                                  "initial_delta": cond.delta, "initial": cond.to_json()},
                       seconds=time.perf_counter() - start)


def check_controller_properties(model, spec: ControllerSpec, pfile, options: CheckOptions | None = None, *,
                                constants=None, label: str = "") -> list:
    """:func:`check_controller` for every property of a PropertyFile; an error in one property becomes its
    error entry, as in ``check_properties``."""

    values = dict(constant_values(pfile, constants))
    controller_initial(model, resolve_options(options, {}))   # a bad --initial: one message, not one per property
    results = []
    for prop in pfile.properties:
        start = time.perf_counter()
        try:
            res = check_controller(model, spec, resolve(prop.formula, values), options, name=prop.name, label=label)
            res = dataclasses.replace(res, formula=str(prop.formula))
        except PctlVarpomdpError as err:
            res = CheckResult(name=prop.name, formula=str(prop.formula), error=str(err), method="error",
                              seconds=time.perf_counter() - start)
        results.append(res)
    return results


__all__ = ["UntilQuery", "check_controller_properties", "until_query", "checker_partition", "policy_partition",
           "certify", "check_controller", "controller_initial", "require_compatible", "model_sha256", "runtime_successes"]
