"""The standard POMDP suite (moves-rwth indefinite-horizon-pomdps) and Storm's belief exploration on it.

The models are PRISM files of the public repository ``moves-rwth/indefinite-horizon-pomdps`` (folder
``models/``; Bork, Junges, Katoen, Quatmann, "Verification of indefinite-horizon POMDPs", ATVA 2020).
Obtain them with ``git clone`` of that repository and pass its ``models`` folder as ``--models DIR``;
nothing is downloaded here.

Storm side (needs stormpy >= 2.0): every run is a child process of its own, so its wall time and peak
resident memory (``wait4``'s ``ru_maxrss``) are its own.  Storm's belief exploration gives one side per
call: ``verify_with_belief_unfolding`` (a lower bound for max, an upper one for min; the value when the
exploration completes) with ``max_exploration_time`` = the budget, then ``verify_with_belief_discretization``
(the other side) at growing resolutions while the budget lasts (it has no time option: a run still going
at the end of the budget is killed and the last finished resolution counts).

    python benchmarks/pomdp_suite.py --models DIR --write PATH [--budget 60]

writes the reference file (``benchmarks/storm_pomdp_suite.json`` is the one made so).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

RESOLUTIONS = (2, 3, 4, 6, 8, 12, 16)
MEMORY_MIB = 2048       # address-space cap of every Storm call (the machine is shared)
# beliefs the unfolding may discover: at about 0.8 KiB per belief (refuel06: 11.2 million beliefs in
# 9.2 GiB when uncapped) this keeps the unfolding's peak under MEMORY_MIB, so it ends with its bound
# instead of failing an allocation
MAX_EXPLORATION_SIZE = 1_500_000


@dataclass(frozen=True)
class SuiteModel:
    """One suite model: PRISM file and property file relative to the repository's ``models/``."""

    name: str
    prism: str
    props: str
    extra: tuple[str, ...] = ()  # properties beyond the .props file (P versions of reward queries)
    constants: tuple[tuple[str, float], ...] = ()  # values of the program's undefined constants

    def const_args(self) -> list[str]:
        """``--const NAME=VALUE`` arguments of ``check``."""
        return [arg for name, value in self.constants for arg in ("--const", f"{name}={value}")]


SUITE = (
    SuiteModel("refuel06", "refuel/refuel06_explicit.prism", "refuel/refuel.props",
               ('Pmax=? [ "notbad" U<=20 "goal" ]',)),
    SuiteModel("refuel08", "refuel/refuel08_explicit.prism", "refuel/refuel.props"),
    SuiteModel("drone4-1", "drone/drone4-1_explicit.prism", "drone/drone.props",
               ('Pmax=? [ "notbad" U<=20 "goal" ]',)),
    SuiteModel("crypt3", "crypt/crypt3.prism", "crypt/crypt.props"),
    SuiteModel("crypt4", "crypt/crypt4.prism", "crypt/crypt.props"),
    SuiteModel("4x4grid-avoid", "grid-avoid/4x4grid-avoid.prism", "grid-avoid/grid-avoid.props"),
    # grid, samplerocks and maze2 ship reward queries (Rmin, outside PCTL); their files name
    # Pmax=? [ F "goal" ] as the probability query to use
    SuiteModel("4x4grid", "grid/4x4grid.prism", "grid/grid.props", ('Pmax=? [ F "goal" ]',)),
    SuiteModel("samplerocks04", "samplerocks/samplerocks04_explicit.prism", "samplerocks/samplerocks.props",
               ('Pmax=? [ F "goal" ]', 'Pmax=? [ F<=20 "goal" ]')),
    SuiteModel("maze2", "maze2/maze2.prism", "maze2/maze2.props",
               ('Pmax=? [ F "goal" ]', 'Pmax=? [ F<=1000000 "goal" ]')),
)
# other models and sizes of the same repository, for checks not tuned on (slippery variants at sl = 0.1)
HELD_BACK = (
    SuiteModel("refuel10", "refuel/refuel10_explicit.prism", "refuel/refuel.props"),
    SuiteModel("drone4-2", "drone/drone4-2_explicit.prism", "drone/drone.props"),
    SuiteModel("drone5-1", "drone/drone5-1_explicit.prism", "drone/drone.props"),
    SuiteModel("crypt5", "crypt/crypt5.prism", "crypt/crypt.props"),
    SuiteModel("crypt6", "crypt/crypt6.prism", "crypt/crypt.props"),
    SuiteModel("4x4grid-avoid-sl", "grid-avoid/4x4grid-avoid-sl.prism", "grid-avoid/grid-avoid.props",
               ('Pmax=? [ !"bad" U<=100 "goal" ]',), (("sl", 0.1),)),
    SuiteModel("4x4grid-sl", "grid/4x4grid-sl.prism", "grid/grid.props", ('Pmax=? [ F "goal" ]',), (("sl", 0.1),)),
    SuiteModel("maze2-sl", "maze2/maze2-sl.prism", "maze2/maze2.props", ('Pmax=? [ F "goal" ]',), (("sl", 0.1),)),
    SuiteModel("samplerocks08", "samplerocks/samplerocks08_explicit.prism", "samplerocks/samplerocks.props",
               ('Pmax=? [ F "goal" ]',)),
)


def suite_properties(models: Path, entry: SuiteModel) -> list[str]:
    """The .props file's properties (one per statement, comments dropped) and the entry's extras."""
    text = (models / entry.props).read_text()
    lines = [line.split("//")[0] for line in text.splitlines()]
    props = [p.strip() for p in " ".join(lines).split(";") if p.strip()]
    return props + list(entry.extra)


def run_measured(cmd: list[str], timeout: float, memory_mib: float | None = None, env: dict | None = None
                 ) -> tuple[int | None, float, float, str]:
    """(exit status or None if killed at ``timeout``, wall s, peak resident MiB, stdout) of one child;
    ``memory_mib`` caps its address space (an allocation past it fails in the child)."""
    def limit():
        if memory_mib is not None:
            cap = int(memory_mib * 2**20)
            resource.setrlimit(resource.RLIMIT_AS, (cap, cap))

    with tempfile.TemporaryFile("w+") as out:
        t = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                preexec_fn=limit, env=env)
        killed = threading.Event()

        def kill():
            killed.set()
            proc.kill()

        timer = threading.Timer(timeout, kill)
        timer.start()
        _, status, usage = os.wait4(proc.pid, 0)  # this child's own rusage, not a running maximum
        seconds = time.perf_counter() - t
        timer.cancel()
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        text = out.read()
    return (None if killed.is_set() else proc.returncode), seconds, usage.ru_maxrss / 1024, text


# ---- Storm, one call per child process -------------------------------------------------------------

def build_storm_pomdp(stormpy, prism: Path, props: list[str], constants: dict | None = None):
    """The POMDP as the suite's export builds it (full build, canonic), with the properties' labels."""
    import stormpy.pomdp

    program = stormpy.parse_prism_program(str(prism))
    if constants:
        program = stormpy.instantiate_constants(program, constants)[0]
    properties = stormpy.parse_properties(";".join(props), program)
    model = stormpy.build_model(program, options=stormpy.BuilderOptions(properties, build_full=True))
    return stormpy.pomdp.make_canonic(model), properties


def _storm_job(spec: dict) -> dict:
    import stormpy
    import stormpy.pomdp

    t = time.perf_counter()
    model, (prop,) = build_storm_pomdp(stormpy, Path(spec["prism"]), [spec["property"]], spec["constants"])
    build_s = time.perf_counter() - t
    t = time.perf_counter()
    try:
        if spec["method"] == "unfolding":
            r = stormpy.pomdp.verify_with_belief_unfolding(model, prop, max_exploration_time=spec["budget"],
                                                           max_exploration_size=spec["max_size"])
        else:
            r = stormpy.pomdp.verify_with_belief_discretization(model, prop, resolution=spec["resolution"])
    except Exception as err:  # Storm raises NotSupportedException for step-bounded POMDP properties
        text = str(err).strip().splitlines()[0]
        return {"refused" if "NotSupported" in text else "error": text, "states": model.nr_states}
    return {"value": float(r.value), "completed": bool(r.completed_exploration),
            "build_s": build_s, "check_s": time.perf_counter() - t, "states": model.nr_states,
            "choices": model.nr_choices, "observations": model.nr_observations,
            "explored_beliefs": r.statistics.explored_beliefs}


def storm_call(prism: Path, prop: str, method: str, budget: float, resolution: int = 0,
               max_size: int = MAX_EXPLORATION_SIZE, constants: dict | None = None) -> dict:
    """One Storm call in a child process: its JSON result plus ``wall_s`` and ``peak_mib``; ``killed``
    if it ran past ``budget`` (plus slack for unfolding, whose time option stops the exploration only)."""
    spec = {"prism": str(prism), "property": prop, "method": method, "budget": int(budget),
            "resolution": resolution, "max_size": max_size, "constants": constants or {}}
    timeout = budget * 2 + 30 if method == "unfolding" else budget
    rc, wall, peak, text = run_measured([sys.executable, __file__, "--storm-job", json.dumps(spec)], timeout,
                                        MEMORY_MIB)
    if rc is None:
        return {"killed": True, "wall_s": wall, "peak_mib": peak}
    if rc != 0:
        return {"error": text.strip().splitlines()[-1] if text.strip() else f"exit {rc}",
                "wall_s": wall, "peak_mib": peak}
    return {**json.loads(text.strip().splitlines()[-1]), "wall_s": wall, "peak_mib": peak}


def storm_bracket(prism: Path, prop: str, budget: float, max_size: int = MAX_EXPLORATION_SIZE,
                  constants: dict | None = None) -> dict:
    """Storm's combined bracket for one property within ``budget`` seconds per side."""
    op = prop.replace(" ", "")
    maximize, reward = op[1:4] == "max", op.startswith("R")
    unfold = storm_call(prism, prop, "unfolding", budget, max_size=max_size, constants=constants)
    out = {"property": prop, "budget_s": budget, "max_exploration_size": max_size, "unfolding": unfold}
    if "refused" in unfold or "value" not in unfold:
        return out
    disc, spent = [], 0.0
    if not unfold["completed"]:
        for res in RESOLUTIONS:
            left = budget - spent
            if left <= 1:
                break
            d = storm_call(prism, prop, "discretization", left, res, constants=constants)
            spent += d["wall_s"]
            disc.append({"resolution": res, **d})
            if "value" not in d:
                break
    out["discretization"] = disc
    done = [d for d in disc if "value" in d]
    if unfold["completed"]:
        lo = hi = unfold["value"]
    elif done:
        other = min(d["value"] for d in done) if maximize else max(d["value"] for d in done)
        lo, hi = (unfold["value"], other) if maximize else (other, unfold["value"])
    else:  # no discretization finished: the trivial other side
        lo, hi = (unfold["value"], float("inf") if reward else 1.0) if maximize else (0.0, unfold["value"])
    out["bracket"] = [lo, hi]
    out["width"] = hi - lo
    out["wall_s"] = unfold["wall_s"] + spent
    out["peak_mib"] = max([unfold["peak_mib"]] + [d["peak_mib"] for d in disc])
    return out


def write_storm_reference(models: Path, path: Path, budget: float, names: list[str] | None,
                          max_size: int = MAX_EXPLORATION_SIZE, held_back: bool = False) -> None:
    import stormpy

    out = {"source": "moves-rwth/indefinite-horizon-pomdps, folder models/",
           "storm": f"stormpy {stormpy.__version__}",
           "how": "python benchmarks/pomdp_suite.py --models DIR --write PATH --budget "
                  f"{budget:g}: unfolding with max_exploration_time={budget:g} s, then discretization at "
                  f"resolutions {list(RESOLUTIONS)} while {budget:g} s last; unfolding capped at each row's "
                  f"max_exploration_size (--max-beliefs), every call at {MEMORY_MIB} MiB of address space; "
                  "each call a child process (wall s and peak resident MiB its own); machine: 2 cores, "
                  "shared with other jobs",
           "models": {}}
    if path.exists():  # keep the entries of models not rerun
        out["models"] = json.loads(path.read_text()).get("models", {})
    for entry in HELD_BACK if held_back else SUITE:
        if names and entry.name not in names:
            continue
        rows = []
        for prop in suite_properties(models, entry):
            row = storm_bracket(models / entry.prism, prop, budget, max_size, dict(entry.constants))
            print(entry.name, json.dumps(row), flush=True)
            rows.append(row)
        out["models"][entry.name] = {"prism": entry.prism, "props": entry.props, "constants": dict(entry.constants),
                                     "properties": rows}
        path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", type=Path, help="the models/ folder of moves-rwth/indefinite-horizon-pomdps")
    ap.add_argument("--write", type=Path, help="write Storm's reference brackets to this JSON file")
    ap.add_argument("--budget", type=float, default=60.0, help="seconds per side (default 60)")
    ap.add_argument("--only", default="", help="comma-separated model names (default: the whole suite)")
    ap.add_argument("--max-beliefs", type=int, default=MAX_EXPLORATION_SIZE,
                    help=f"max_exploration_size of the unfolding (default {MAX_EXPLORATION_SIZE})")
    ap.add_argument("--held-back", action="store_true", help="the held-back models (HELD_BACK) instead of SUITE")
    ap.add_argument("--storm-job", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.storm_job:
        print(json.dumps(_storm_job(json.loads(args.storm_job))))
        return
    if args.models is None or args.write is None:
        ap.error("--models DIR and --write PATH are required")
    write_storm_reference(args.models, args.write, args.budget, [n for n in args.only.split(",") if n],
                          args.max_beliefs, args.held_back)


if __name__ == "__main__":
    main()
