"""Time Storm (stormpy, sparse engine) on a DRN file: run with a Python that has stormpy installed.

    python storm_check.py MODEL.drn 'Pmax=? [ F<=100 "goal" ]' [--runs R]

Not part of the package and not a dependency: bench_mdp.py calls it through
``--storm-python`` so that both tools check the same model in one run.
Prints one line ``storm: parse=<s> check=<median wall s> check_cpu=<median CPU s> value=<v> ...``.
"""

import argparse
import time

import stormpy
from timing import median_time   # benchmarks/, this script's folder


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("drn")
    ap.add_argument("prop")
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    t = time.perf_counter()
    model = stormpy.build_model_from_drn(args.drn)
    parse_s = time.perf_counter() - t
    props = stormpy.parse_properties(args.prop)
    timed = median_time(lambda: stormpy.model_checking(model, props[0]), args.runs)
    value = timed.result.get_value(model.initial_states[0])
    print(f"storm: parse={parse_s:.3f} check={timed.wall:.3f} check_cpu={timed.cpu:.3f} value={value!r} "
          f"states={model.nr_states} transitions={model.nr_transitions}")


if __name__ == "__main__":
    main()
