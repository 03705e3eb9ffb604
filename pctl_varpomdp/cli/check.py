"""`pctl-varpomdp check MODEL PROPS`: check PCTL properties on a model.

PROPS is a property file (.pctl/.props) or the literal text of properties.
Exit status: 0 all satisfied (queries count as fine), 1 some violated,
3 some unknown and none violated, 2 bad input or any property errored.
Under ``--expect``: 0 when every ``// RESULT`` expectation holds, 1 otherwise.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from pctl_varpomdp.errors import PctlVarpomdpError


def add_arguments(parser) -> None:
    parser.add_argument("model", metavar="MODEL", help="model file (.json, .npz or Storm's .drn)")
    parser.add_argument("props", metavar="PROPS", help="property file, or the text of properties")
    parser.add_argument("--json", action="store_true", help='print {"model": ..., "properties": [...]} as JSON')
    parser.add_argument("--seed", type=int, default=0, help="seed of every random draw (default 0)")
    parser.add_argument("--belief-points", type=int, metavar="M", help="PBVI belief points")
    parser.add_argument("--samples", type=int, metavar="L", help="observation samples per state for PBVI")
    parser.add_argument("--episodes", type=int, metavar="N", help="Monte Carlo episodes for the policy's lower bound")
    parser.add_argument("--confidence", type=float, default=0.99, metavar="C",
                        help="confidence 1 - delta of the statistical bounds (default 0.99)")
    parser.add_argument("--mode", choices=("paper", "history"), help="PBVI mode (default: the planner's)")
    parser.add_argument("--policy", metavar="OUT.json", help="write the PBVI policies to this JSON file")
    parser.add_argument("--const", action="append", default=[], metavar="NAME=VAL",
                        help="set an undefined (or override a) constant of the property file; repeatable")
    parser.add_argument("--expect", action="store_true",
                        help="compare results with the // RESULT comments; exit 0 iff all hold")
    parser.add_argument("--quiet", action="store_true", help="no progress output")
    parser.add_argument("--plot", metavar="FILE.png", help="plot bracket and estimate against the horizon")


def _progress(args):
    if args.quiet or not sys.stderr.isatty():
        return None

    def report(message: str) -> None:
        sys.stderr.write("\r\x1b[K" + str(message))
        sys.stderr.flush()

    return report


def exit_status(results) -> int:
    if any(r.error is not None for r in results):
        return 2
    verdicts = {r.verdict for r in results}
    if "violated" in verdicts:
        return 1
    if "unknown" in verdicts:
        return 3
    return 0


def _write_policies(path: str, results) -> None:
    entries = []
    for r in results:
        if r.policy is None:
            continue
        to_json = getattr(r.policy, "to_json", None)
        if to_json is None:
            raise PctlVarpomdpError("--policy: this planner's policy cannot be written as JSON")
        entries.append({"name": r.name, "formula": r.formula, "policy": to_json()})
    if not entries:
        print("check: --policy: no property ran the PBVI planner, so there is no policy to write", file=sys.stderr)
    from pctl_varpomdp.serialise import write_text

    write_text(path, json.dumps({"policies": entries}, indent=2, allow_nan=False), "--policy")


def _plot(path: str, model, pfile, results, check_kwargs) -> None:
    from pctl_varpomdp import plotting
    from pctl_varpomdp.logic import ast, constant_values, resolve, step_limit

    values = constant_values(pfile, check_kwargs.get("constants"))
    for prop, res in zip(pfile.properties, results):
        f = prop.formula
        if res.error is None and isinstance(f, (ast.ProbBound, ast.ProbQuery)):
            resolved = resolve(f, values)
            k = step_limit(getattr(resolved.path, "bound", None))
            if k is not None:
                plotting.plot_horizon_sweep(path, model, resolved, list(range(0, max(k, 1) + 1)),
                                            check_kwargs={key: v for key, v in check_kwargs.items()
                                                          if key != "constants"})
                return
    raise PctlVarpomdpError("--plot needs a P operator with a bounded path formula (e.g. F<=10) among the properties")


def run(args) -> int:
    from pctl_varpomdp.checking import check_properties
    from pctl_varpomdp.checking.expect import compare
    from pctl_varpomdp.logic import parse_const_options
    from pctl_varpomdp.logic.loading import load_property_argument
    from pctl_varpomdp.model.io import load_model
    from pctl_varpomdp.report import render_json, render_table
    from pctl_varpomdp.serialise import check_writable

    if not (0.0 < args.confidence < 1.0):
        raise PctlVarpomdpError(f"--confidence must lie strictly between 0 and 1, got {args.confidence}")
    for flag in ("belief_points", "samples", "episodes"):
        v = getattr(args, flag)
        if v is not None and v <= 0:
            raise PctlVarpomdpError(f"--{flag.replace('_', '-')} must be a positive integer, got {v}")
    if args.seed < 0:
        raise PctlVarpomdpError(f"--seed must be a non-negative integer, got {args.seed}")
    for flag in ("policy", "plot"):
        if getattr(args, flag):
            check_writable(getattr(args, flag), f"--{flag}")
    constants = parse_const_options(args.const)
    model = load_model(args.model)
    pfile = load_property_argument(args.props, args.const, require_properties=True)
    if args.plot:
        from pctl_varpomdp import plotting  # noqa: F401  (fail early, before the long check)
    progress = _progress(args)
    kwargs = dict(seed=args.seed, belief_points=args.belief_points, samples=args.samples, episodes=args.episodes,
                  confidence=args.confidence, mode=args.mode, constants=constants or None, progress=progress)
    results = check_properties(model, pfile, **kwargs)
    if progress is not None:
        sys.stderr.write("\r\x1b[K")
        sys.stderr.flush()
    name = model.name or Path(args.model).stem
    if args.json:
        print(render_json(name, results))
    else:
        print(render_table(results, model=model))
    if args.policy:
        _write_policies(args.policy, results)
    if args.plot:
        _plot(args.plot, model, pfile, results, kwargs)
    if args.expect:
        outcomes = compare(pfile.properties, results)
        failed = [o for o in outcomes if not o.passed]
        stream = sys.stderr if args.json else sys.stdout
        if not outcomes:
            print("check --expect: no property has a // RESULT expectation", file=sys.stderr)
        for o in failed:
            print(f"EXPECTATION FAILED {o.name or o.formula}: expected {o.expected}, got {o.got}", file=stream)
        if outcomes and not failed:
            print(f"check --expect: all {len(outcomes)} expectations hold", file=stream)
        return 1 if failed else 0
    return exit_status(results)
