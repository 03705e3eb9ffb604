"""Fixtures shared by the whole suite: small models built in code, and the CLI in a subprocess.

``paper_mdp`` / ``paper_pomdp`` are the paper's three-state example without and
with an AR(1) observation model; ``random_mdp``, ``sample_inside`` and
``permuted`` are model factories (session-scoped, so hypothesis tests can use
them: every model is a frozen value).  ``run_cli(*args)`` runs
``python -m pctl_varpomdp.cli ARGS`` as a user would, ``run_cli.start(*args)`` starts it to be signalled.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse as sp

from pctl_varpomdp.model.varpomdp import ObservationModel, VarPomdp

PAPER_T1 = np.array([[0.2, 0.7, 0.1], [0.2, 0.5, 0.3], [0.0, 0.0, 1.0]])
PAPER_T2 = np.array([[0.3, 0.5, 0.2], [0.25, 0.65, 0.1], [0.0, 0.0, 1.0]])


def _paper_model(observable: bool) -> VarPomdp:
    """The paper's three-state example (docs/semantics.md); optionally with a 1-D AR(1) observation model."""
    obs = None
    if not observable:
        obs = ObservationModel(lags=np.array([[[[0.5]]], [[[-0.5]]], [[[0.0]]]]),
                               offsets=np.array([[0.0], [1.0], [3.0]]), covs=np.ones((3, 1, 1)))
    return VarPomdp(states=("s0", "s1", "s2"), actions=("a1", "a2"),
                    transitions=(sp.csr_array(PAPER_T1), sp.csr_array(PAPER_T2)),
                    labels={"Fail": np.array([False, False, True]), "on_lane": np.array([True, True, False])},
                    initial_belief=np.array([1.0, 0.0, 0.0]), observations=obs, name="paper")


def _random_mdp(rng: np.random.Generator, S: int, A: int, *, density: float = 0.5, interval: float = 0.0,
               labels: int = 2, point_belief: bool = True, observable: bool = True) -> VarPomdp:
    """Random (interval) MDP with sparse rows; ``interval`` > 0 widens each entry by up to that much."""
    mats, lows, highs = [], [], []
    for _ in range(A):
        mask = rng.random((S, S)) < density
        mask[np.arange(S), rng.integers(0, S, S)] = True
        w = np.where(mask, rng.random((S, S)) + 0.05, 0.0)
        P = w / w.sum(axis=1, keepdims=True)
        mats.append(sp.csr_array(P))
        if interval > 0:
            lo = np.where(mask, np.clip(P - interval * rng.random((S, S)), 0.0, 1.0), 0.0)
            hi = np.where(mask, np.clip(P + interval * rng.random((S, S)), 0.0, 1.0), 0.0)
            # same pattern as the point matrix, explicit zeros kept
            lows.append(_on_pattern(lo, mats[-1]))
            highs.append(_on_pattern(hi, mats[-1]))
    lab = {f"l{i}": rng.random(S) < 0.35 for i in range(labels)}
    if point_belief:
        b0 = np.zeros(S)
        b0[0] = 1.0
    else:
        b0 = rng.dirichlet(np.ones(S))
    obs = None
    if not observable:
        obs = ObservationModel(lags=np.zeros((S, 0, 1, 1)), offsets=rng.normal(size=(S, 1)), covs=np.ones((S, 1, 1)))
    return VarPomdp(states=tuple(f"s{i}" for i in range(S)), actions=tuple(f"a{i}" for i in range(A)),
                    transitions=tuple(mats), labels=lab, initial_belief=b0, observations=obs,
                    transitions_lower=tuple(lows) if interval > 0 else None,
                    transitions_upper=tuple(highs) if interval > 0 else None, name="random")


def _sample_inside(rng: np.random.Generator, model: VarPomdp) -> VarPomdp:
    """A point model whose rows lie inside the intervals (rows that fail the draw keep the point estimate)."""
    mats = []
    for P, L, U in zip(model.transitions, model.transitions_lower, model.transitions_upper):
        P, L, U = P.toarray(), L.toarray(), U.toarray()
        c = L + rng.random(P.shape) * (U - L)
        c = np.where(U > 0, c, 0.0)
        s = c.sum(axis=1, keepdims=True)
        c = np.divide(c, s, out=P.copy(), where=s > 0)
        ok = np.all((c >= L - 1e-12) & (c <= U + 1e-12), axis=1) & (np.abs(c.sum(axis=1) - 1) < 1e-9)
        mats.append(sp.csr_array(np.where(ok[:, None], c, P)))
    return VarPomdp(states=model.states, actions=model.actions, transitions=tuple(mats), labels=model.labels,
                    initial_belief=model.initial_belief)


def _on_pattern(dense: np.ndarray, pattern: sp.csr_array) -> sp.csr_array:
    rows = np.repeat(np.arange(pattern.shape[0]), np.diff(pattern.indptr))
    return sp.csr_array((dense[rows, pattern.indices], pattern.indices.copy(), pattern.indptr.copy()),
                        shape=pattern.shape)


def _permuted(model: VarPomdp, perm: np.ndarray) -> VarPomdp:
    """The same model with states reordered (new state j is old state perm[j]) and renamed."""
    point = tuple(sp.csr_array(t.toarray()[np.ix_(perm, perm)]) for t in model.transitions)
    lower = upper = None
    if model.is_interval:
        lower = tuple(_on_pattern(t.toarray()[np.ix_(perm, perm)], p) for t, p in zip(model.transitions_lower, point))
        upper = tuple(_on_pattern(t.toarray()[np.ix_(perm, perm)], p) for t, p in zip(model.transitions_upper, point))
    obs = model.observations
    if obs is not None:
        obs = ObservationModel(obs.lags[perm], obs.offsets[perm], obs.covs[perm])
    return VarPomdp(states=tuple(f"renamed_{model.states[i]}" for i in perm), actions=model.actions,
                    transitions=point, labels={k: v[perm] for k, v in model.labels.items()},
                    initial_belief=model.initial_belief[perm], observations=obs,
                    transitions_lower=lower, transitions_upper=upper)


@pytest.fixture(scope="session")
def paper_mdp() -> VarPomdp:
    return _paper_model(observable=True)


@pytest.fixture(scope="session")
def paper_pomdp() -> VarPomdp:
    return _paper_model(observable=False)


@pytest.fixture(scope="session")
def random_mdp():
    """``random_mdp(rng, S, A, *, density, interval, labels, point_belief, observable)``."""
    return _random_mdp


@pytest.fixture(scope="session")
def sample_inside():
    """``sample_inside(rng, interval_model)``: a point model inside the intervals."""
    return _sample_inside


@pytest.fixture(scope="session")
def permuted():
    """``permuted(model, perm)``: the same model with states reordered and renamed."""
    return _permuted


class _Cli:
    """The CLI as a user starts it, in a fresh interpreter: ``run_cli(*args)`` runs it to the end,
    ``run_cli.start(*args)`` starts it for tests that signal it, ``run_cli.each(argvs)`` runs many
    argument lists in one interpreter.  ``env`` adds variables to this
    process's environment; ``without=("stormpy",)`` runs it as if those modules were not installed.
    The one place tests start the CLI (tests/test_layout.py checks it)."""

    @staticmethod
    def argv(*args, without: tuple[str, ...] = ()) -> list[str]:
        if not without:
            return [sys.executable, "-m", "pctl_varpomdp.cli", *map(str, args)]
        # a None entry in sys.modules makes `import name` raise ImportError, as a missing extra does
        code = (f"import sys; sys.modules.update(dict.fromkeys({list(without)!r})); "
                "from pctl_varpomdp.cli import main; sys.exit(main(sys.argv[1:]))")
        return [sys.executable, "-c", code, *map(str, args)]

    @staticmethod
    def _env(env: dict[str, str] | None) -> dict[str, str] | None:
        return None if env is None else {**os.environ, **env}

    def __call__(self, *args, cwd=None, timeout: float = 300, input: str | None = None,
                 env: dict[str, str] | None = None, without: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
        """Text output captured, any exit status; a traceback on stderr fails the test, since every
        error must reach the user as one message."""
        proc = subprocess.run(self.argv(*args, without=without), capture_output=True, text=True, cwd=cwd,
                              timeout=timeout, input=input, env=self._env(env))
        assert "Traceback" not in proc.stderr, proc.stderr
        return proc

    def each(self, argvs: list[list[str]], *, timeout: float = 300) -> list[tuple[int | str, str]]:
        """(exit status, stderr) of every argument list, run in turn by ONE interpreter through the
        entry point (an interpreter per list would cost seconds each); an escaped exception's status
        is "traceback" (its traceback is in that stderr, not this process's)."""
        proc = subprocess.run([sys.executable, "-c", _EACH], input=json.dumps([list(map(str, a)) for a in argvs]),
                              capture_output=True, text=True, timeout=timeout)
        assert proc.returncode == 0, proc.stderr
        return [(code, err) for code, err in json.loads(proc.stdout)]

    def start(self, *args, cwd=None, env: dict[str, str] | None = None) -> subprocess.Popen:
        """A running CLI (text pipes for stdout and stderr) in its own process group, so
        ``os.killpg(proc.pid, SIGINT)`` is a Ctrl-C at a terminal.  SIGINT is reset to its default
        in the child: a shell that starts pytest in the background ignores it, and Python would then
        install no KeyboardInterrupt handler."""
        return subprocess.Popen(self.argv(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                cwd=cwd, env=self._env(env), start_new_session=True,
                                preexec_fn=_default_sigint)


# argument lists (JSON on stdin) through the real entry point, one after another in one interpreter:
# [exit status ("traceback" if one escaped), stderr] per list, as JSON on stdout
_EACH = r"""
import contextlib, io, json, sys, traceback
from pctl_varpomdp.cli import main
out = []
for argv in json.loads(sys.stdin.read()):
    err, std = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 2
        except BaseException:
            code = "traceback"
            traceback.print_exc(file=err)
    out.append([code, err.getvalue()])
print(json.dumps(out))
"""


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture(scope="session")
def run_cli() -> _Cli:
    """``run_cli(*args, cwd=None, timeout=300, input=None, env=None, without=())`` -> ``CompletedProcess``;
    ``run_cli.start(*args, cwd=None, env=None)`` -> ``subprocess.Popen``; ``run_cli.each([argv, ...])``
    -> ``[(status, stderr), ...]`` from one interpreter."""
    return _Cli()
