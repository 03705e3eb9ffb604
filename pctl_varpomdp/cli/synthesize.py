"""`pctl-varpomdp synthesize MODEL PROPERTY --out CONTROLLER.json`: the certified controller behind a bracket.

A thin layer over :func:`pctl_varpomdp.controller.synthesize` (docs/controllers.md).
"""

from __future__ import annotations


def add_arguments(parser) -> None:
    parser.add_argument("model", metavar="MODEL", help="model file (.json, .npz or Storm's .drn)")
    parser.add_argument("property", metavar="PROPERTY",
                        help="one P operator on an until, e.g. 'Pmin=? [ F<=10 \"off_lane\" ]'")
    parser.add_argument("--out", required=True, metavar="CONTROLLER.json", help="controller file to write")
    parser.add_argument("--const", action="append", default=[], metavar="NAME=VAL",
                        help="set a constant of the property (e.g. --const H=10); repeatable")
    opts = parser.add_argument_group("check settings (as for `check`)")
    opts.add_argument("--seed", type=int, help="seed of every random draw (default 0)")
    opts.add_argument("--confidence", type=float, metavar="C", help="confidence 1 - delta (default 0.99)")
    opts.add_argument("--episodes", type=int, metavar="N", help="Monte Carlo episodes (default 10000)")
    opts.add_argument("--unbounded-horizon", dest="unbounded_horizon", type=int, metavar="K",
                      help="horizon of a VAR controller of an unbounded U (discrete ones have none)")
    opts.add_argument("--belief-points", dest="belief_points", type=int, metavar="M", help="PBVI points per stage")
    opts.add_argument("--samples", type=int, metavar="L", help="observation samples per state for PBVI")
    opts.add_argument("--time-limit", dest="time_limit", type=float, metavar="SEC",
                      help="budget of the discrete-observation belief search (default 60); building the "
                           "controller after it takes at most a quarter of it more, then its exact evaluation")
    opts.add_argument("--memory-limit", dest="memory_limit", type=float, metavar="MiB",
                      help="peak memory of the belief search, as for `check` (default 2048)")


def run(args) -> int:
    from pctl_varpomdp.checking.options import CheckOptions
    from pctl_varpomdp.controller import synthesize, write_controller
    from pctl_varpomdp.logic import parse_const_options
    from pctl_varpomdp.model.io import load_model
    from pctl_varpomdp.serialise import check_writable

    settings = {k: getattr(args, k) for k in ("seed", "confidence", "episodes", "unbounded_horizon",
                                               "belief_points", "samples", "time_limit", "memory_limit")
                if getattr(args, k) is not None}
    options = CheckOptions().with_(**settings)
    check_writable(args.out, "--out")
    result = synthesize(load_model(args.model), args.property, options,
                        constants=parse_const_options(args.const) or None)
    write_controller(result.spec, args.out)
    c = result.spec.certificate
    print(f"checker:     [{result.checker.lower:.6g}, {result.checker.upper:.6g}]  ({result.checker_method})")
    print(f"controller:  {result.spec.kind}, {result.spec.source}, "
          f"{f'horizon {result.spec.horizon}' if result.spec.horizon else 'no horizon'} "
          f"(it {'maximises' if result.spec.objective == 'max' else 'minimises'} the until of {c.property})")
    print(f"certificate: [{c.lower:.6g}, {c.upper:.6g}]  {c.bound_side} bound {c.bound:.6g}  confidence "
          f"{c.confidence:g}  ({'exact' if c.exact else 'statistical'}: {c.method})")
    if c.runtime_episodes:
        print(f"runtime:     rate {c.runtime_successes / c.runtime_episodes:.6g} over {c.runtime_episodes} "
              "episodes on the point model")
    for note in result.notes:
        print(f"note: {note}")
    print(f"wrote {args.out}")
    return 0
