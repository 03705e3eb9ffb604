"""Benchmark: save/load of a large sparse model as JSON, npz and Storm's DRN.

    python benchmarks/bench_model_io.py [--states 200000] [--actions 3] [--successors 10]
                                        [--repeats 3] [--interval] [--formats .json,.npz,.drn]

Generates a random fully observable model (about ``successors`` distinct
successors per state-action), then reports median wall and CPU times of
``save_model`` / ``load_model`` for each format, the file sizes, and how the
JSON load splits into ``json.loads`` and building + validating the model.
The DRN file is generated here only (about 190 MB for the default model), and
its load must stay under 8 s (twice the JSON load of the same model).
"""

from __future__ import annotations

from timing import median_time, pin_blas_threads

pin_blas_threads()

import argparse  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402

from pctl_varpomdp.model import VarPomdp  # noqa: E402
from pctl_varpomdp.model.io import load_model, model_from_dict, save_model, validate_model  # noqa: E402


def generate(rng: np.random.Generator, num_states: int, num_actions: int, successors: int,
             interval: bool) -> VarPomdp:
    S = num_states
    point, lower, upper = [], [], []
    for _ in range(num_actions):
        cols = rng.integers(0, S, size=(S, successors))
        cols.sort(axis=1)
        keep = np.ones_like(cols, dtype=bool)
        keep[:, 1:] = cols[:, 1:] != cols[:, :-1]  # drop repeated successors
        weights = rng.random((S, successors)) * keep
        probs = weights / weights.sum(axis=1, keepdims=True)
        counts = keep.sum(axis=1)
        indptr = np.r_[0, np.cumsum(counts)].astype(np.int32)
        m = sp.csr_array((probs[keep], cols[keep].astype(np.int32), indptr), shape=(S, S))
        point.append(m)
        if interval:
            lower.append(sp.csr_array((m.data * 0.9, m.indices, m.indptr), shape=(S, S)))
            upper.append(sp.csr_array((np.minimum(1.0, m.data * 1.1 + 0.01), m.indices, m.indptr),
                                      shape=(S, S)))
    goal = np.zeros(S, dtype=bool)
    goal[rng.choice(S, size=max(1, S // 100), replace=False)] = True
    belief = np.zeros(S)
    belief[0] = 1.0
    return VarPomdp(states=tuple(f"s{i}" for i in range(S)), actions=tuple(f"a{i}" for i in range(num_actions)),
                    transitions=tuple(point), labels={"goal": goal}, initial_belief=belief,
                    transitions_lower=tuple(lower) if interval else None,
                    transitions_upper=tuple(upper) if interval else None,
                    name="bench", delta=0.05 if interval else None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=200_000)
    parser.add_argument("--actions", type=int, default=3)
    parser.add_argument("--successors", type=int, default=10)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--interval", action="store_true", help="also store lower/upper bounds")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--formats", default=".json,.npz,.drn", help="comma-separated suffixes")
    args = parser.parse_args()

    model = generate(np.random.default_rng(args.seed), args.states, args.actions, args.successors, args.interval)
    print(f"model: {model.num_states} states, {model.num_actions} actions, {model.num_transitions} transitions"
          f"{', interval' if args.interval else ''}; median of {args.repeats} runs")
    print(f"validate_model (in memory): {median_time(lambda: validate_model(model), args.repeats).wall:8.3f} s")
    with tempfile.TemporaryDirectory() as tmp:
        for suffix in args.formats.split(","):
            if suffix == ".drn" and args.interval:
                print(".drn   skipped: DRN holds point transitions only")
                continue
            path = Path(tmp) / f"model{suffix}"
            save = median_time(lambda: save_model(model, path), args.repeats)
            load = median_time(lambda: load_model(path), args.repeats)
            loaded = load_model(path)
            assert all(np.array_equal(a.data, b.data) and np.array_equal(a.indices, b.indices)
                       for a, b in zip(model.transitions, loaded.transitions)), "round trip changed the model"
            size = path.stat().st_size / 2**20
            print(f"{suffix:5}  save {save.wall:8.3f} s (CPU {save.cpu:.3f})   load {load.wall:8.3f} s (CPU {load.cpu:.3f})"
                  f"   size {size:8.1f} MiB")
            if suffix == ".json":
                text = path.read_text()
                parsed = median_time(lambda: json.loads(text), args.repeats)
                t_parse = parsed.wall
                t_build = median_time(lambda: model_from_dict(parsed.result), args.repeats).wall
                print(f"       load = read + json.loads {t_parse:.3f} s + model_from_dict {t_build:.3f} s")


if __name__ == "__main__":
    main()
