"""Validation of synthesised controllers (docs/controllers.md#validation): for each model and property,
the checker's bracket, the certificate of the controller ``synthesize`` writes, whether its certified
bound is the checker's (``=``) or tighter (``better``: a discrete controller whose exact value beats the
belief search's bound), and the rate of N runtime episodes (default 10^5) against the certificate.

Run:  python benchmarks/validate_controllers.py [--episodes 100000] [--demo DIR] [--threads 1]

``--demo DIR``: also the demo's learned models (after ``pctl-varpomdp demo --out DIR``): the controller
synthesised on DIR/model.json and re-certified (``check --controller``) on DIR/model-more-data.json.
Runtime episodes run the controller's own code (controller/runtime.py's batched filter and policy, or
the finite-state controller's moves) in a world simulated from the point model (an FSC without a horizon
for FSC_EPISODE_STEPS steps: its rate is held to its certificate for that many steps from below); "inside" means the rate lies in the certificate's bracket up to
4 standard errors (an interval model's bracket is for every model inside its intervals, so its point
model's rate must lie in it too).
"""

from __future__ import annotations

import argparse
import sys

from timing import pin_blas_threads

pin_blas_threads(sys.argv)

import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from pctl_varpomdp import load_model  # noqa: E402
from pctl_varpomdp.controller import check_controller, synthesize  # noqa: E402
from pctl_varpomdp.controller.evaluation import FSC_EPISODE_STEPS, runtime_successes, until_query  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CASES = [
    ("tests/model/storm/maze_2.drn", 'Pmax=? [ !"bad" U<=10 "goal" ]'),
    ("tests/model/storm/maze_2.drn", 'Pmax=? [ !"bad" U "goal" ]'),
    ("tests/model/storm/maze_2.drn", 'Pmax=? [ F "goal" ]'),
    ("tests/checking/storm_pomdp/maze_concise.drn", 'Pmax=? [ !"bad" U<=12 "goal" ]'),
    ("tests/checking/storm_pomdp/maze_concise.drn", 'Pmin=? [ F<=12 "bad" ]'),
    ("tests/checking/storm_pomdp/maze_concise.drn", 'Pmax=? [ F<=10 "goal" ]'),
    ("tests/checking/storm_pomdp/maze_concise.drn", 'Pmin=? [ F<=10 "goal" ]'),
    ("tests/checking/storm_pomdp/maze_concise.drn", 'Pmax=? [ F<=1000 "goal" ]'),
    ("tests/checking/storm_pomdp/maze_concise.drn", 'Pmax=? [ !"bad" U "goal" ]'),
    ("specs/paper-example.json", 'Pmax=? [ true U<=4 "Fail" ]'),
    ("specs/paper-example.json", 'Pmin=? [ true U<=4 "Fail" ]'),
    ("specs/paper-example-3d.json", 'Pmax=? [ true U<=4 "Fail" ]'),
]


def _runtime_rate(spec, model, prop, episodes, seed):
    q = until_query(model, prop, require_optimum=False)
    return runtime_successes(np.random.default_rng(seed), spec, model, q, episodes) / episodes


def _floor(res, model, prop):
    """The lower end the runtime rate is held to: the certificate's; for an FSC without a horizon, whose
    episodes stop after FSC_EPISODE_STEPS steps, its certificate for that many steps (the rate estimates
    P(yes within them), which lies between that and the unbounded value)."""
    c = res.spec.certificate
    if res.spec.fsc_actions is None or res.spec.horizon or until_query(model, prop, require_optimum=False).horizon:
        return c.lower
    q = until_query(model, prop, require_optimum=False)
    bounded = prop.replace(" U ", f" U<={FSC_EPISODE_STEPS} ").replace("[ F ", f"[ F<={FSC_EPISODE_STEPS} ")
    assert q.negated is False and bounded != prop
    return check_controller(model, res.spec, bounded.replace("Pmax=?", "P=?").replace("Pmin=?", "P=?")).lower


def _line(name, prop, res, rate, episodes, floor):
    c = res.spec.certificate
    printed = res.checker.lower if c.bound_side == "lower" else res.checker.upper
    se = np.sqrt(max(rate * (1 - rate), 1.0 / episodes) / episodes)
    inside = floor - 4 * se <= rate <= c.upper + 4 * se
    gain = (c.bound - printed) if c.bound_side == "lower" else (printed - c.bound)
    versus = "=" if abs(gain) <= 1e-9 else ("better" if gain > 0 else "WORSE")
    print(f"{name:<22} {prop:<34} {res.spec.source:<9} checker [{res.checker.lower:.6f}, {res.checker.upper:.6f}]  "
          f"certificate [{c.lower:.6f}, {c.upper:.6f}] {'exact' if c.exact else 'conf ' + format(c.confidence, 'g')}  "
          f"certified bound vs checker's: {versus}  runtime rate {rate:.6f} ({episodes} episodes) inside: {inside}")
    return inside and versus != "WORSE"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=100_000)
    p.add_argument("--demo", metavar="DIR")
    p.add_argument("--threads", default="1")
    args = p.parse_args()
    cases = [(ROOT / f, prop) for f, prop in CASES]
    if args.demo:
        cases += [(Path(args.demo) / "model.json", 'Pmin=? [ F<=10 "off_lane" ]'),
                  (Path(args.demo) / "model.json", 'Pmax=? [ F<=10 "off_lane" ]')]
    ok = True
    for i, (path, prop) in enumerate(cases):
        model = load_model(path)
        t0 = time.perf_counter()
        res = synthesize(model, prop, episodes=args.episodes)
        rate = _runtime_rate(res.spec, model, prop, args.episodes, seed=1000 + i)
        ok &= _line(path.stem, prop, res, rate, args.episodes, _floor(res, model, prop))
        print(f"{'':<22} ({time.perf_counter() - t0:.1f} s)")
        if args.demo and path.name == "model.json" and prop.startswith("Pmin"):
            more = load_model(path.with_name("model-more-data.json"))
            again = check_controller(more, res.spec, prop.replace("Pmin", "P"), episodes=args.episodes)
            rate2 = _runtime_rate(res.spec, more, prop, args.episodes, seed=2000 + i)
            print(f"{'  re-certified on':<22} model-more-data.json: [{again.lower:.6f}, {again.upper:.6f}] "
                  f"confidence {again.confidence:g}; runtime rate {rate2:.6f}; {again.method}")
    print("every certified bound is the checker's or better, every runtime rate inside its certificate:", ok)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
