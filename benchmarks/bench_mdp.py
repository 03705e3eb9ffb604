"""Benchmark: Pmax=? [ F<=100 "goal" ] on a generated sparse MDP.

200,000 states, 3 actions, about 10 successors per state-action (6 million
transitions).  Reports load time (npz via ``load_model``), precomputation
(Sat sets, Prob0 partition, row block), value-iteration time (median of runs)
and how close one step comes to the memory-bandwidth bound.

    python benchmarks/bench_mdp.py [--states N] [--horizon K] [--runs R] [--storm-python PY]

``--storm-python PY`` (a Python with stormpy installed, e.g. in its own venv;
stormpy is not a dependency) writes the model in Storm's explicit DRN format
(``save_model``), times our DRN load, and times Storm's parse and sparse engine on
the same file in the same run (benchmarks/storm_check.py).
"""

from __future__ import annotations

from timing import median_time, pin_blas_threads

pin_blas_threads()

import argparse  # noqa: E402
import os  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402

from pctl_varpomdp.checking import mdp, partition, propositional  # noqa: E402
from pctl_varpomdp.logic import ast  # noqa: E402
from pctl_varpomdp.model.io import load_model, save_model  # noqa: E402
from pctl_varpomdp.model.varpomdp import VarPomdp  # noqa: E402


def generate(num_states: int, num_actions: int, successors: int, goal_fraction: float, seed: int) -> VarPomdp:
    """Random sparse MDP: each state-action moves to ``successors`` distinct-ish random states."""
    rng = np.random.default_rng(seed)
    S = num_states
    mats = []
    for _ in range(num_actions):
        rows = np.repeat(np.arange(S), successors)
        # mostly local successors (as in structured models) plus far jumps
        local = (rows + rng.integers(-50, 51, rows.size)) % S
        far = rng.integers(0, S, rows.size)
        cols = np.where(rng.random(rows.size) < 0.7, local, far)
        probs = rng.random(rows.size) + 0.05
        m = sp.csr_array((probs, (rows, cols)), shape=(S, S))
        m.sum_duplicates()
        m = sp.csr_array(sp.diags_array(1.0 / m.sum(axis=1)) @ m)
        mats.append(m)
    goal = rng.random(S) < goal_fraction
    b0 = np.zeros(S)
    b0[0] = 1.0
    return VarPomdp(states=tuple(f"s{i}" for i in range(S)), actions=tuple(f"a{i}" for i in range(num_actions)),
                    transitions=tuple(mats), labels={"goal": goal}, initial_belief=b0, name="bench")


def copy_bandwidth(nbytes: int = 1 << 29, runs: int = 5) -> float:
    """Bytes moved per second by np.copyto (read + write) on a large array."""
    src = np.ones(nbytes // 8)
    dst = np.empty_like(src)
    return 2 * src.nbytes / min(median_time(lambda: np.copyto(dst, src), runs).times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--states", type=int, default=200_000)
    ap.add_argument("--actions", type=int, default=3)
    ap.add_argument("--successors", type=int, default=10)
    ap.add_argument("--horizon", type=int, default=100)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--storm-python", help="Python interpreter with stormpy, to compare with Storm in one run")
    args = ap.parse_args()

    model = generate(args.states, args.actions, args.successors, 0.01, args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.npz"
        save_model(model, path)
        t = time.perf_counter()
        model = load_model(path)
        load_s = time.perf_counter() - t
    nnz = model.num_transitions
    print(f"model: {model.num_states} states, {model.num_actions} actions, {nnz} transitions "
          f"({nnz / (model.num_states * model.num_actions):.2f} per state-action)")
    print(f"load (npz, load_model incl. validation): {load_s:.3f} s")

    formula = ast.Label("goal")
    t = time.perf_counter()
    right = propositional.sat(model, formula)
    left = np.ones(model.num_states, bool)
    part = partition.until_partition(model, left, right, args.horizon, maximize=True)
    pre_s = time.perf_counter() - t
    t = time.perf_counter()
    block = mdp.row_block(model, np.flatnonzero(part.maybe), "point")
    block_s = time.perf_counter() - t
    print(f"precomputation (Sat, Prob0 within {args.horizon} steps): {pre_s:.3f} s; "
          f"maybe={int(part.maybe.sum())} no={int(part.no.sum())} yes={int(part.yes.sum())}")
    print(f"row block of the maybe states (stacked (A*m, S) CSR): {block_s:.3f} s")

    medians, cpu_medians, values = {}, {}, {}
    for threads in sorted({1, mdp._threads()}):
        mdp.MAX_THREADS = threads
        timed = median_time(lambda: mdp.bounded_until_values(model, part, args.horizon, maximize=True), args.runs)
        values[threads] = float(model.initial_belief @ timed.result)
        medians[threads], cpu_medians[threads] = timed.wall, timed.cpu
        print(f"value iteration ({args.horizon} steps, incl. row block), {threads} thread(s): median "
              f"{medians[threads]:.3f} s wall, {cpu_medians[threads]:.3f} s CPU (all threads) over {args.runs} runs "
              f"({1e3 * medians[threads] / args.horizon:.2f} ms/step)")
    assert len(set(values.values())) == 1, values  # threads split rows only: identical results
    it_s = min(medians.values())
    print(f"Pmax=? [ F<={args.horizon} \"goal\" ] = {values[1]:.12g} from s0")

    P = block.point
    rows, m = P.shape[0], block.states.size
    per_step = (P.nnz * (8 + 4)            # data + column indices
                + (rows + 1) * P.indptr.itemsize
                + P.nnz * 8                # gathers of x (upper estimate: no cache reuse)
                + rows * 8                 # y = P @ x
                + rows * 8 + m * 8 * 2)    # reshape/max reads y, scatter writes v
    per_step_min = P.nnz * 12 + (rows + 1) * P.indptr.itemsize + model.num_states * 8 + rows * 8 * 2 + m * 16
    bw = copy_bandwidth()
    step_s = it_s / args.horizon
    print(f"bytes per step: {per_step / 1e6:.1f} MB (x gathered per entry) / {per_step_min / 1e6:.1f} MB "
          f"(x read once); np.copyto bandwidth {bw / 1e9:.2f} GB/s")
    print(f"bandwidth bound per step: {1e3 * per_step_min / bw:.2f}-{1e3 * per_step / bw:.2f} ms; "
          f"measured {1e3 * step_s:.2f} ms ({per_step_min / step_s / 1e9:.2f}-{per_step / step_s / 1e9:.2f} GB/s "
          f"= {per_step_min / step_s / bw:.2f}-{per_step / step_s / bw:.2f} of copy bandwidth)")
    if args.storm_python:
        import subprocess
        with tempfile.TemporaryDirectory() as tmp:
            drn = Path(tmp) / "bench.drn"
            t = time.perf_counter()
            save_model(model, drn)
            print(f"DRN written in {time.perf_counter() - t:.1f} s ({drn.stat().st_size / 1e6:.0f} MB)")
            t, c = time.perf_counter(), time.process_time()
            load_model(drn)
            print(f"our DRN load: {time.perf_counter() - t:.2f} s wall, {time.process_time() - c:.2f} s CPU "
                  f"(Storm's parse of the same file below)")
            out = subprocess.run([args.storm_python, str(Path(__file__).with_name("storm_check.py")), str(drn),
                                  f'Pmax=? [ F<={args.horizon} "goal" ]', "--runs", str(args.runs)],
                                 capture_output=True, text=True)
        print(out.stdout.strip() or out.stderr.strip()[-2000:])
        fields = dict(kv.split("=", 1) for kv in out.stdout.split()[1:] if "=" in kv)
        if "check" in fields:
            storm_s, storm_cpu = float(fields["check"]), float(fields["check_cpu"])
            print(f"iteration time / Storm's check time: wall {it_s / storm_s:.3f}, single-thread CPU "
                  f"{cpu_medians[1] / storm_cpu:.3f} (target <= 0.15); "
                  f"values differ by {abs(float(fields['value']) - values[1]):.2e}")
    print(f"load average during the run: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(f"target 0.15 x 16.7 s (a reference time of Storm on this model) = 2.5 s: wall {it_s:.3f} s, "
          f"single-thread CPU {cpu_medians[1]:.3f} s")


if __name__ == "__main__":
    main()
