"""Transition-interval constructions compared on a learned model's own counts.

    pctl-varpomdp demo --out DIR
    python benchmarks/bench_intervals.py DIR/model.json [--horizon 10] [--label off_lane] [--multiples 1,5,10]

For every interval formula of ``learn --interval`` (and, for reference, Clopper-Pearson at the
realised visit counts with the union over entries only, which is NOT valid at a random visit
count), rebuilds the model's intervals from ``metadata.transition_counts`` at the model's delta and
prints the mean and largest interval width, the robust (every model inside the intervals)
fully observable value of ``Pmax=? [ F<=H label ]`` -- the certified upper of the POMDP bracket --
and the robust blind value, the exact side of its lower end. ``--multiples`` repeats this with
m x the counts at the same frequencies (a projection, see pctl_varpomdp.model.counts).
Deterministic: no timing, no random draws. ``--policy`` also runs the checker (PBVI, seed 0, 10^4
episodes) on the default intervals at each multiple and prints the executed policy's bound for every
model inside the intervals (``details.robust_policy_bound``) beside the blind and the robust fully
observable lower values.
"""

from __future__ import annotations

from timing import pin_blas_threads

pin_blas_threads()

import argparse  # noqa: E402
from dataclasses import replace  # noqa: E402

import numpy as np  # noqa: E402

from pctl_varpomdp.checking import blind, mdp  # noqa: E402
from pctl_varpomdp.checking.partition import Partition  # noqa: E402
from pctl_varpomdp.model.sparse import dense_csr  # noqa: E402
from pctl_varpomdp.model.counts import recorded_counts, scaled_model  # noqa: E402
from pctl_varpomdp.model.intervals import BOUNDS, clopper_pearson  # noqa: E402
from pctl_varpomdp.model.io import load_model  # noqa: E402


def exact_sides(model, label: str, horizon: int) -> tuple[float, float]:
    target = model.label_mask(label)
    part = Partition(yes=target, no=np.zeros_like(target), maybe=~target)
    upper = float(model.initial_belief @ mdp.bounded_until_values(model, part, horizon, maximize=True,
                                                                     nature="max"))
    lower = blind.best_blind_sequence(model, part, horizon, maximize=True, nature="min").value
    return upper, float(lower)


def fixed_n_reference(model):
    """Clopper-Pearson at the realised n, union over entries only (not valid at a random n)."""
    counts = recorded_counts(model)
    n = np.maximum(counts.sum(axis=2, keepdims=True), 1)
    lower, upper = clopper_pearson(counts, n, model.delta / counts.size)
    upper = np.minimum(upper, 1.0 - (lower.sum(axis=2, keepdims=True) - lower))
    return replace(model, transitions_lower=tuple(dense_csr(x) for x in lower),
                   transitions_upper=tuple(dense_csr(x) for x in upper))


def widths(model) -> np.ndarray:
    lo = np.stack([m.toarray() for m in model.transitions_lower])
    hi = np.stack([m.toarray() for m in model.transitions_upper])
    return hi - lo


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", help="a learned model file (with metadata.transition_counts)")
    parser.add_argument("--horizon", type=int, default=10)
    parser.add_argument("--label", default="off_lane")
    parser.add_argument("--multiples", default="1", help="comma-separated count multiples (default 1)")
    parser.add_argument("--policy", action="store_true", help="also the coupled policy bound (runs PBVI)")
    args = parser.parse_args(argv)
    base = load_model(args.model)
    counts = recorded_counts(base)
    print(f"{args.model}: {counts.size} entries, {int(counts.sum())} transitions counted, delta {base.delta}; "
          f"Pmax=? [ F<={args.horizon} \"{args.label}\" ]")
    print("| multiple | intervals | mean width | max width | certified upper | robust blind lower |")
    print("|---|---|---|---|---|---|")
    for m in (int(x) for x in args.multiples.split(",")):
        rows = []
        for bound in BOUNDS:
            meta = dict(base.metadata, interval_bound=bound)
            rows.append((bound, scaled_model(replace(base, metadata=meta), m)))
        if m == 1:
            rows.append(("Clopper-Pearson at the realised n (not valid)", fixed_n_reference(base)))
        for name, model in rows:
            w = widths(model)
            up, lo = exact_sides(model, args.label, args.horizon)
            print(f"| {m} | {name} | {w.mean():.4f} | {w.max():.4f} | {up:.4f} | {lo:.6f} |")
    if args.policy:
        from pctl_varpomdp.checking import check

        formula = f'Pmax=? [ F<={args.horizon} "{args.label}" ]'
        print("| multiple | robust policy bound | blind | robust fully observable lower (ceiling) |")
        print("|---|---|---|---|")
        for m in (int(x) for x in args.multiples.split(",")):
            model = scaled_model(base, m)
            r = check(model, formula, data_needed=False)
            target = model.label_mask(args.label)
            part = Partition(yes=target, no=np.zeros_like(target), maybe=~target)
            ceiling = float(model.initial_belief @ mdp.bounded_until_values(model, part, args.horizon,
                                                                            maximize=True, nature="min"))
            print(f"| {m} | {r.details['robust_policy_bound']:.6f} | {r.details['blind_value']:.6f} | "
                  f"{ceiling:.6f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
