"""Discrete-observation POMDPs: this project's certified brackets against Storm's belief exploration.

Run:  python benchmarks/bench_pomdp.py [--runs 3] [--threads 1] [--write-reference PATH]

On the same DRN files (the Storm-exported fixtures of tests/checking/storm_pomdp and
tests/model/storm) it reports, for unbounded reachability, the bracket width reached against
wall time for both tools: ours is one call of ``check`` (lower and upper bound together); Storm's
two one-sided runs are combined into a bracket -- ``verify_with_belief_unfolding`` (a lower bound
for max, an upper one for min) at growing exploration sizes and ``verify_with_belief_discretization``
(the other side) at growing resolutions.  For step-bounded until it reports our time to a bracket
of width <= 0.01 (growing ``--time-limit`` of ``check``) and whether Storm accepts the property (it refuses
step-bounded properties on POMDPs), also on random 3-observation POMDPs (ours only: DRN cannot
hold random observations).  Times are medians over ``--runs``; BLAS threads are pinned
(threadpoolctl).  stormpy is optional: without it the Storm columns say so.
``--write-reference`` stores Storm's values for the test fixtures (needs stormpy).

``--suite --models DIR`` (DIR: the ``models/`` folder of the public repository
moves-rwth/indefinite-horizon-pomdps, see benchmarks/pomdp_suite.py; needs stormpy to build the
PRISM files) runs ``check`` on every suite model and property (the models' .props files; reward
queries are left out: PCTL here has none) in a child process with the same time budget as Storm
(``--time-limit S``, passed on to ``check --time-limit`` where ``check`` has it, else a kill after
1.5 S + 30 s; 4096 MiB of address space as a guard, check's own memory budget being 2048 MiB resident),
and prints bracket, width, wall time and peak resident memory against Storm's belief
exploration: rerun live, or read from ``--storm-reference benchmarks/storm_pomdp_suite.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import pomdp_suite  # noqa: E402  (benchmarks/ is on sys.path when this script runs)
from timing import median_time  # noqa: E402
from pctl_varpomdp.checking import check  # noqa: E402
from pctl_varpomdp.checking.options import CheckOptions  # noqa: E402
from pctl_varpomdp.model.io import load_model  # noqa: E402

FIXTURES = ROOT / "tests" / "checking" / "storm_pomdp"
CASES = [  # (DRN file, unbounded properties, step-bounded properties)
    (ROOT / "tests" / "model" / "storm" / "maze_2.drn",
     ['Pmax=? [ !"bad" U "goal" ]', 'Pmin=? [ F "goal" ]'],
     ['Pmax=? [ F<=8 "goal" ]', 'Pmin=? [ !"bad" U<=8 "goal" ]']),
    (ROOT / "tests" / "model" / "storm" / "3x3grid.drn",
     ['Pmax=? [ F "goal" ]'],
     ['Pmax=? [ F<=4 "goal" ]', 'Pmax=? [ F<=6 "goal" ]']),
    (FIXTURES / "storm_maze.drn",   # Storm's own DRN (stormpy.examples drn_pomdp_maze), rounded rows
     ['Pmax=? [ F "goal" ]', 'Pmin=? [ F "goal" ]'],
     ['Pmax=? [ F<=6 "goal" ]']),
    (FIXTURES / "maze_concise.drn",
     ['Pmax=? [ !"bad" U "goal" ]', 'Pmin=? [ !"bad" U "goal" ]'],
     ['Pmax=? [ !"bad" U<=10 "goal" ]', 'Pmin=? [ !"bad" U<=10 "goal" ]', 'Pmax=? [ !"bad" U<=20 "goal" ]']),
]
STORM_SIZES = (100, 1_000, 10_000, 100_000)
STORM_RESOLUTIONS = (2, 4, 8)
TIME_LIMITS = (0.5, 2.0, 8.0, 30.0)   # s: the time limits of check tried in turn


def _median_time(fn, runs: int):
    timed = median_time(fn, runs)
    return timed.wall, timed.result


def _storm():
    try:
        import stormpy
        import stormpy.pomdp
    except ImportError:
        return None
    return stormpy


def _storm_model(stormpy, drn: Path):
    """The DRN as Storm reads it, with choice labels (belief exploration needs them)."""
    opts = stormpy.io.DirectEncodingParserOptions()
    opts.build_choice_labeling = True
    return stormpy.build_model_from_drn(str(drn), options=opts)


def storm_unbounded(stormpy, drn: Path, prop: str, runs: int) -> list[tuple[str, float, float, bool]]:
    """[(setting, median seconds, value, completed)] of Storm's two one-sided belief-exploration methods."""
    model = _storm_model(stormpy, drn)
    formula = stormpy.parse_properties(prop)[0]
    rows = []
    for size in STORM_SIZES:
        t, r = _median_time(lambda: stormpy.pomdp.verify_with_belief_unfolding(
            model, formula, max_exploration_size=size), runs)
        rows.append((f"unfold {size}", t, float(r.value), bool(r.completed_exploration)))
        if r.completed_exploration:
            break
    for res in STORM_RESOLUTIONS:
        t, r = _median_time(lambda: stormpy.pomdp.verify_with_belief_discretization(
            model, formula, resolution=res), runs)
        rows.append((f"discretize {res}", t, float(r.value), True))
    return rows


def storm_bounded_refusal(stormpy, drn: Path, prop: str) -> str:
    model = _storm_model(stormpy, drn)
    try:
        r = stormpy.pomdp.verify_with_belief_unfolding(model, stormpy.parse_properties(prop)[0])
        return f"accepted: {r.value}"
    except Exception as err:  # Storm raises NotSupportedException for step bounds on POMDPs
        return f"refused ({str(err).split(':')[0]})"


def ours(model, prop: str, runs: int, time_limit: float | None = None):
    """(median s, result) of the public ``check`` on ``model`` (a path or a model) with ``time_limit`` s."""
    model = load_model(model) if isinstance(model, Path) else model
    opts = CheckOptions() if time_limit is None else CheckOptions(time_limit=time_limit)
    return _median_time(lambda: check(model, prop, options=opts), runs)


def _to_width(model, prop: str, runs: int, width: float = 0.01):
    """(time limit, median s, result) of the first of ``TIME_LIMITS`` giving a bracket of ``width``."""
    for limit in TIME_LIMITS:
        t, r = ours(model, prop, runs, limit)
        if r.upper - r.lower <= width:
            break
    return limit, t, r


def random_pomdp(seed: int, S: int = 10, A: int = 3, Z: int = 3):
    """A random stochastic POMDP with Z observations (sparse transitions, dense observation rows),
    labels ``goal`` (one state) and ``bad`` (one trap); DRN cannot hold random observations."""
    import scipy.sparse as sp

    from pctl_varpomdp.model import DiscreteObservations, VarPomdp

    rng = np.random.default_rng(seed)
    T = rng.dirichlet(np.ones(S), size=(A, S)) * (rng.random((A, S, S)) < 0.5)
    T[:, np.arange(S), rng.integers(0, S, S)] += 0.05
    T /= T.sum(-1, keepdims=True)
    O = rng.dirichlet(np.ones(Z), size=S)
    yes, no = np.zeros(S, bool), np.zeros(S, bool)
    yes[0], no[1] = True, True
    return VarPomdp(tuple(f"s{i}" for i in range(S)), tuple(f"a{i}" for i in range(A)),
                    [sp.csr_array(T[a]) for a in range(A)], {"goal": yes, "bad": no}, rng.dirichlet(np.ones(S)),
                    observations=DiscreteObservations(tuple(f"z{i}" for i in range(Z)), sp.csr_array(O)))


def random_rows(runs: int) -> None:
    """Step-bounded Pmax / Pmin on random 3-observation POMDPs: time limit and time to width <= 0.01."""
    print()
    print("| random POMDP (S=10, A=3, Z=3), k = 9 | optimum | time limit to width <= 0.01 | median s | width |")
    print("|---|---|---|---|---|")
    for seed in range(5):
        model = random_pomdp(seed)
        for optimum in ("max", "min"):
            limit, t, r = _to_width(model, f'P{optimum}=? [ !"bad" U<=9 "goal" ]', runs)
            print(f"| seed {seed} | {optimum} | {limit:g} s | {t:.3f} | {r.upper - r.lower:.2g} |")


def write_reference(stormpy, path: Path) -> None:
    """Storm's brackets for every unbounded case: the completed unfolding is the belief MDP's value;
    otherwise [unfolding at the largest size, finest discretization] (both sound one-sided)."""
    out = {}
    for drn, unbounded, _ in CASES:
        entry = []
        for prop in unbounded:
            rows = storm_unbounded(stormpy, drn, prop, 1)
            unfold = [r for r in rows if r[0].startswith("unfold")][-1]
            disc = [r for r in rows if r[0].startswith("discretize")][-1]
            lo, hi = sorted((unfold[2], disc[2]))
            if unfold[3]:
                lo = hi = unfold[2]
            entry.append({"formula": prop, "storm_lower": lo, "storm_upper": hi,
                          "unfolding": unfold[0], "unfolding_complete": unfold[3], "discretization": disc[0]})
        out[drn.name] = {"file": str(drn.relative_to(ROOT)), "properties": entry}
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")


def _check_has_time_limit() -> bool:
    out = subprocess.run([sys.executable, "-m", "pctl_varpomdp.cli", "check", "--help"], capture_output=True,
                         text=True, env=_child_env())
    return "--time-limit" in out.stdout


def _child_env() -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               MKL_NUM_THREADS="1")
    return env


def ours_suite(prism: Path, prop: str, time_limit: float, budgeted: bool, const_args: list[str]) -> dict:
    """One ``check`` of one property in a child process: bracket, wall s, peak MiB (or why none)."""
    cmd = [sys.executable, "-m", "pctl_varpomdp.cli", "check", str(prism), prop, "--json", "--quiet", *const_args]
    if budgeted:
        cmd += ["--time-limit", f"{time_limit:g}"]
    timeout = 1.5 * time_limit + 30
    # the address-space cap only guards the machine: check keeps its own --memory-limit (resident, 2048 MiB)
    rc, wall, peak, text = pomdp_suite.run_measured(cmd, timeout, 2 * pomdp_suite.MEMORY_MIB, env=_child_env())
    row = {"wall_s": wall, "peak_mib": peak}
    if rc is None:
        return {**row, "none": f"no answer in {timeout:.0f} s (killed)"}
    try:
        (result,) = json.loads(text[text.index("{"):text.rindex("}") + 1])["properties"]
    except (ValueError, KeyError):
        return {**row, "none": f"exit {rc}: {text.strip().splitlines()[-1][:120] if text.strip() else ''}"}
    if result.get("error"):
        return {**row, "none": f"error: {result['error'][:120]}"}
    return {**row, "bracket": [result["lower"], result["upper"]], "width": result["upper"] - result["lower"]}


def _storm_rows(models: Path, entry, reference: dict | None, time_limit: float) -> list[dict]:
    if reference is not None:
        return reference["models"].get(entry.name, {}).get("properties", [])
    return [pomdp_suite.storm_bracket(models / entry.prism, p, time_limit, constants=dict(entry.constants))
            for p in pomdp_suite.suite_properties(models, entry)]


def _cell(row: dict) -> str:
    """'bracket | width | s | MiB' of one tool's row (Storm's rows keep a refused call's figures in 'unfolding')."""
    unfold = row.get("unfolding") or {}
    wall, peak = row.get("wall_s", unfold.get("wall_s", 0.0)), row.get("peak_mib", unfold.get("peak_mib", 0.0))
    if "bracket" not in row:
        why = row.get("none") or ("refused (step bound)" if "refused" in unfold else unfold.get("error", "no answer"))
        return f"{why} | - | {wall:.1f} | {peak:.0f}"
    lo, hi = row["bracket"]
    return f"[{lo:.5f}, {hi:.5f}] | {hi - lo:.3g} | {wall:.1f} | {peak:.0f}"


def _is_reward(prop: str) -> bool:
    return prop.replace(" ", "").split(":")[-1].startswith("R")


def suite(models: Path, time_limit: float, reference_path: Path | None, names: list[str],
          held_back: bool = False) -> None:
    """The suite table: per model and property, Storm's and our bracket, width, seconds, peak MiB."""
    reference = json.loads(reference_path.read_text()) if reference_path else None
    budgeted = _check_has_time_limit()
    print(f"time limit {time_limit:g} s per property; ours: check "
          + (f"--time-limit {time_limit:g}" if budgeted else "with its defaults (it has no --time-limit), "
             f"killed after {1.5 * time_limit + 30:.0f} s")
          + "; Storm: " + (f"stored rows of {reference_path}" if reference else "run now (benchmarks/pomdp_suite.py)"))
    print("| model | property | Storm bracket | Storm width | Storm s | Storm MiB "
          "| our bracket | our width | our s | our MiB |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for entry in pomdp_suite.HELD_BACK if held_back else pomdp_suite.SUITE:
        if names and entry.name not in names:
            continue
        storm = {r["property"]: r for r in _storm_rows(models, entry, reference, time_limit)}
        for prop in pomdp_suite.suite_properties(models, entry):
            if _is_reward(prop):
                continue  # outside PCTL here
            ours = ours_suite(models / entry.prism, prop, time_limit, budgeted, entry.const_args())
            srow = storm.get(prop, {"none": "not run"})
            print(f"| {entry.name} | `{prop}` | {_cell(srow)} | {_cell(ours)} |", flush=True)
        # width against time: Storm's unfolding, then each finished discretization
        for prop, row in storm.items():
            unfold = row.get("unfolding", {})
            if "value" not in unfold or unfold.get("completed") or _is_reward(prop):
                continue
            t, points = unfold["wall_s"], []
            for d in row.get("discretization", []):
                t += d["wall_s"]
                if "value" in d:
                    points.append(f"{t:.1f} s: {abs(d['value'] - unfold['value']):.3g}")
            print(f"|   | Storm width against time, `{prop}` | " + "; ".join(points) + " | | | | | | | |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--write-reference", type=Path, default=None)
    ap.add_argument("--suite", action="store_true", help="the POMDP suite against Storm (needs --models)")
    ap.add_argument("--models", type=Path, help="models/ folder of moves-rwth/indefinite-horizon-pomdps")
    ap.add_argument("--time-limit", type=float, default=60.0, help="seconds per property, both tools (default 60)")
    ap.add_argument("--storm-reference", type=Path, help="Storm's rows from this JSON instead of rerunning Storm")
    ap.add_argument("--only", default="", help="comma-separated suite model names (default: all)")
    ap.add_argument("--held-back", action="store_true", help="the held-back models of benchmarks/pomdp_suite.py")
    args = ap.parse_args()
    if args.suite:
        if args.models is None:
            ap.error("--suite needs --models DIR (the models/ folder of moves-rwth/indefinite-horizon-pomdps)")
        suite(args.models, args.time_limit, args.storm_reference, [n for n in args.only.split(",") if n],
              args.held_back)
        return
    stormpy = _storm()
    with threadpool_limits(args.threads):
        if args.write_reference is not None:
            if stormpy is None:
                sys.exit("--write-reference needs stormpy")
            write_reference(stormpy, args.write_reference)
            return
        if stormpy is None:
            print("stormpy is not installed: Storm columns are skipped")
        print("| model | property | tool / setting | median s | bracket | width |")
        print("|---|---|---|---|---|---|")
        for drn, unbounded, bounded in CASES:
            for prop in unbounded:
                for limit in TIME_LIMITS[:3]:
                    t, r = ours(drn, prop, args.runs, limit)
                    print(f"| {drn.stem} | `{prop}` | ours, --time-limit {limit:g} | {t:.3f} | "
                          f"[{r.lower:.6f}, {r.upper:.6f}] | {r.upper - r.lower:.2g} |")
                if stormpy is not None:
                    rows = storm_unbounded(stormpy, drn, prop, args.runs)
                    unf = [x for x in rows if x[0].startswith("unfold")]
                    dis = [x for x in rows if x[0].startswith("discretize")]
                    # pair the i-th exploration size with the i-th resolution (the last one repeated)
                    for i, u in enumerate(unf):
                        d = dis[min(i, len(dis) - 1)]
                        lo, hi = (u[2], u[2]) if u[3] else sorted((u[2], d[2]))
                        setting = f"{u[0]} (complete)" if u[3] else f"{u[0]} + {d[0]}"
                        seconds = u[1] if u[3] else u[1] + d[1]
                        print(f"| {drn.stem} | `{prop}` | Storm {setting} | {seconds:.3f} | "
                              f"[{lo:.6f}, {hi:.6f}] | {hi - lo:.2g} |")
        print()
        print("| model | property | our time limit to width <= 0.01 | median s | bracket | Storm |")
        print("|---|---|---|---|---|---|")
        for drn, _, bounded in CASES:
            for prop in bounded:
                limit, t, r = _to_width(load_model(drn), prop, args.runs)
                storm = storm_bounded_refusal(stormpy, drn, prop) if stormpy is not None else "stormpy not installed"
                print(f"| {drn.stem} | `{prop}` | {limit:g} s | {t:.3f} | [{r.lower:.6f}, {r.upper:.6f}] | {storm} |")
        random_rows(args.runs)


if __name__ == "__main__":
    main()
