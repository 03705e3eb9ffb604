"""`pctl-varpomdp check MODEL PROPS`: check PCTL properties on a model.

PROPS is a property file (.pctl/.props) or the literal text of properties.
Exit status: 0 all satisfied (queries count as fine), 1 some violated,
3 some unknown and none violated, 2 bad input or any property errored, 130
interrupted (Ctrl-C: the properties checked so far are printed in full, the
running one with the bracket reached so far, marked interrupted).
Under ``--expect``: 0 when every ``// RESULT`` expectation holds, 1 otherwise.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from pctl_varpomdp.errors import PctlVarpomdpError
from pctl_varpomdp.model.formats import help_text


def _belief_rows(path: str):
    """``--user-beliefs FILE``: rows of probabilities, comma- or space-separated (CSV, .npy)."""
    import numpy as np

    try:
        rows = np.load(path) if path.endswith(".npy") else np.loadtxt(path, delimiter="," if path.endswith(".csv")
                                                                          else None, ndmin=2)
    except (OSError, ValueError) as err:
        raise argparse.ArgumentTypeError(f"cannot read belief rows from {path}: {err}") from None
    return tuple(map(tuple, np.atleast_2d(rows).tolist()))


def _names(text: str) -> tuple[str, ...]:
    return tuple(x.strip() for x in text.split(",") if x.strip())


def add_arguments(parser) -> None:
    from pctl_varpomdp.checking.options import INTERVAL_POLICIES, PBVI_MODES

    parser.add_argument("model", metavar="MODEL", help=help_text())
    parser.add_argument("props", metavar="PROPS", help="property file, or the text of properties")
    parser.add_argument("--json", action="store_true", help='print {"model": ..., "properties": [...]} as JSON')
    parser.add_argument("--policy", metavar="OUT.json", help="write the PBVI policies to this JSON file")
    parser.add_argument("--controller", metavar="CONTROLLER.json",
                        help="the value of this controller (from `synthesize`) instead of the optimum over policies")
    parser.add_argument("--const", action="append", default=[], metavar="NAME=VAL",
                        help="set an undefined (or override a) constant of the property file, or an "
                             "undefined constant of a .prism model; repeatable")
    parser.add_argument("--expect", action="store_true",
                        help="compare results with the // RESULT comments; exit 0 iff all hold")
    parser.add_argument("--quiet", action="store_true", help="no progress output")
    parser.add_argument("--plot", metavar="FILE.png", help="plot bracket and estimate against the horizon")
    # check settings: dest = the CheckOptions setting of the same name, None = its default
    opts = parser.add_argument_group("check settings (pctl_varpomdp.CheckOptions)")
    opts.add_argument("--seed", type=int, help="seed of every random draw (default 0)")
    opts.add_argument("--confidence", type=float, metavar="C",
                      help="confidence 1 - delta of the statistical bounds (default 0.99)")
    opts.add_argument("--episodes", type=int, metavar="N", help="Monte Carlo episodes for the policy's bound")
    opts.add_argument("--unbounded-horizon", dest="unbounded_horizon", type=int, metavar="K",
                      help="horizon of the policy/blind side of an unbounded U on a POMDP (default: adaptive)")
    opts.add_argument("--time-limit", dest="time_limit", type=float, metavar="SECONDS",
                      help="time budget of the belief search on a discrete-observation POMDP, per property "
                           "(default 60)")
    opts.add_argument("--memory-limit", dest="memory_limit", type=float, metavar="MiB",
                      help="peak resident memory the belief search may reach (default 2048)")
    opts.add_argument("--target-width", dest="target_width", type=float, metavar="W",
                      help="stop the belief search once the bracket is this narrow (default: exact up to rounding)")
    opts.add_argument("--interval-policy", dest="interval_policy", choices=INTERVAL_POLICIES,
                      help="interval models: put the policy's bound for every model inside the intervals into "
                           "the bracket (robust, the default), keep policy bounds out (exclude) or put the "
                           "point-model bound in (point: certifies the point model only)")
    opts.add_argument("--exact-only", dest="exact_only", action="store_const", const=True,
                      help="no PBVI planning or simulation: the bracket is the fully observable and blind bounds")
    opts.add_argument("--no-data-needed", dest="data_needed", action="store_const", const=False,
                      help="do not project unknown verdicts of learned models to more data")
    opts.add_argument("--beam-width", dest="beam_width", type=int, metavar="W",
                      help="width of the blind-sequence beam search when |A|^k is too large to enumerate")
    opts.add_argument("--initial", metavar="STATE|S=P,...|robust",
                      help="initial belief: a state or a distribution stated as an assumption (repeated in the "
                           "output), or 'robust': every bound over a confidence set for b0 from a learned model's "
                           "first-mode counts, its delta added to the confidence (default: the model's b0, on a "
                           "learned model an estimate)")
    opts.add_argument("--mode", choices=PBVI_MODES, help="PBVI mode (default: history)")
    opts.add_argument("--belief-points", dest="belief_points", type=int, metavar="M",
                      help="PBVI belief points per stage")
    opts.add_argument("--samples", type=int, metavar="L", help="observation samples per state for PBVI")
    opts.add_argument("--belief-sources", dest="belief_sources", type=_names, metavar="A,B,..",
                      help="where PBVI belief points come from (default: all sources)")
    opts.add_argument("--user-beliefs", dest="user_beliefs", type=_belief_rows, metavar="FILE",
                      help="extra PBVI belief points: one probability row per line (.csv, whitespace, .npy)")
    opts.add_argument("--block-bytes", dest="block_bytes", type=int, metavar="B",
                      help="size of one PBVI score block in bytes")


def settings_from(args) -> dict:
    """The check settings given on the command line (flags named as the CheckOptions settings)."""
    from pctl_varpomdp.checking.options import CheckOptions

    return {name: getattr(args, name) for name in CheckOptions.setting_names()
            if getattr(args, name, None) is not None}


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


def _load_inputs(args):
    """(model, property file) of MODEL and PROPS.  A PRISM model (built by Storm) takes the ``--const``
    values of the constants its program declares; properties this project's parser rejects (expression
    atoms such as ``F correct=1``) are parsed by Storm against the program and checked as Storm prints
    them, the expressions as the labels Storm builds for them (docs/model-format.md#prism)."""
    from pctl_varpomdp.errors import SpecError
    from pctl_varpomdp.logic import parse_const_options
    from pctl_varpomdp.logic.loading import load_property_argument, read_property_text
    from pctl_varpomdp.model.io import load_model

    if Path(args.model).suffix.lower() != ".prism":
        return load_model(args.model), load_property_argument(args.props, args.const, require_properties=True)
    from pctl_varpomdp.model import prism

    program = prism.parse_program(args.model)
    constants = parse_const_options(args.const)
    declared = prism.constant_names(program)
    program = prism.instantiate(program, {k: v for k, v in constants.items() if k in declared}, args.model)
    prop_consts = [f"{k}={v}" for k, v in constants.items() if k not in declared]
    try:
        pfile = load_property_argument(args.props, prop_consts, require_properties=True)
        return prism.build_model(program, source=args.model, name=Path(args.model).stem), pfile
    except SpecError as ours:
        text, source = read_property_text(args.props)
        try:
            props = prism.storm_properties(program, text, source)
        except SpecError as storms:  # neither parser takes it: both say where
            raise SpecError(f"{ours}\n{storms}") from None
    model = prism.build_model(program, props, source=args.model, name=Path(args.model).stem)
    texts = prism.storm_property_texts(program, props, model)
    return model, load_property_argument("".join(t + ";\n" for t in texts), prop_consts, require_properties=True)


def _where(i: int, prop, props: str) -> str:
    """``property 3 (props.pctl, line 12)``: where a property stands in PROPS (a file or the text)."""
    if prop.line is None:
        return f"property {i}"
    return f"property {i} ({props if Path(props).is_file() else 'PROPS'}, line {prop.line})"


def _label(result, i: int) -> str:
    return result.name or f"#{i}"


def _results(args, model, pfile, options, constants):
    """The optimum over policies of every property (and the --plot sweep) or, with ``--controller``,
    that controller's value (and the sweep of the optimum)."""
    from pctl_varpomdp.checking.sweep import CheckedFile, check_file, sweep_first_bounded

    if not args.controller:
        return check_file(model, pfile, options=options, constants=constants, sweep=bool(args.plot))
    from pctl_varpomdp.controller import check_controller_properties, read_controller

    results = check_controller_properties(model, read_controller(args.controller), pfile, options,
                                          constants=constants, label=args.controller)
    sweep = sweep_first_bounded(model, pfile, options=options, constants=constants) if args.plot else None
    return CheckedFile(results, sweep)


def run(args) -> int:
    from pctl_varpomdp.checking import CheckInterrupted
    from pctl_varpomdp.checking.expect import compare
    from pctl_varpomdp.checking.options import CheckOptions
    from pctl_varpomdp.checking.sweep import CheckedFile
    from pctl_varpomdp.errors import CheckError
    from pctl_varpomdp.logic import parse_const_options
    from pctl_varpomdp.report import render_json, render_table
    from pctl_varpomdp.serialise import check_writable

    try:
        options = CheckOptions().with_(**settings_from(args))
    except PctlVarpomdpError as err:  # name the flag: every message starts with the setting's name
        msg = str(err)
        flag = next((n for n in CheckOptions.setting_names() if msg.startswith((n + " ", n + ":"))), None)
        raise PctlVarpomdpError(f"--{flag.replace('_', '-')}: {msg}" if flag else msg) from None
    for flag in ("policy", "plot"):
        if getattr(args, flag):
            check_writable(getattr(args, flag), f"--{flag}")
    constants = parse_const_options(args.const)
    model, pfile = _load_inputs(args)
    if args.expect and not any(p.expected is not None for p in pfile.properties):
        raise PctlVarpomdpError(f"--expect: no property in {args.props} has a // RESULT expectation, so there is "
                                "nothing to compare; add e.g. '// RESULT: true' before a property")
    if args.plot:
        from pctl_varpomdp import plotting   # fail early (no matplotlib), before the long check
    options = dataclasses.replace(options, progress=_progress(args))
    try:
        checked = _results(args, model, pfile, options, constants or None)
        stopped = False
    except CheckInterrupted as stop:   # Ctrl-C: print what was checked, the running one as reached so far
        checked, stopped = CheckedFile(stop.results), True
    except CheckError as err:
        raise PctlVarpomdpError(f"--plot: {err}" if args.plot and "horizon sweep" in str(err) else str(err)) from None
    results = checked.results
    if options.progress is not None:
        sys.stderr.write("\r\x1b[K")
        sys.stderr.flush()
    unchecked = [p.name or p.formula for p in pfile.properties[len(results):]] if stopped else []
    for i, r in enumerate(results, 1):
        if r.error is not None:
            print(f"pctl-varpomdp check: error: property {_label(r, i)}: {r.error}", file=sys.stderr)
    outcomes = compare(pfile.properties[:len(results)], results) if args.expect else None
    name = model.name or Path(args.model).stem
    if args.json:
        print(render_json(name, results, expectations=outcomes, model=model, unchecked=unchecked if stopped else None))
    else:
        print(render_table(results, model=model, name=name))
    if stopped:
        print(f"pctl-varpomdp check: interrupted: {sum(not r.interrupted for r in results)} of "
              f"{len(pfile.properties)} properties checked" + (f"; not checked: {', '.join(map(str, unchecked))}"
                                                               if unchecked else ""), file=sys.stderr)
        return 130
    if args.policy:
        _write_policies(args.policy, results)
    if args.plot:
        plotting.plot_sweep(args.plot, checked.sweep)
    if outcomes is not None:
        return _expectation_status(outcomes, pfile, args, sys.stderr if args.json else sys.stdout)
    return exit_status(results)


def _expectation_status(outcomes, pfile, args, stream) -> int:
    """``--expect``: print every failed expectation (or that all hold); 1 when one failed, else 0."""
    checked = [o for o in outcomes if o is not None]
    failed = [o for o in checked if not o.passed]
    for i, (prop, o) in enumerate(zip(pfile.properties, outcomes), 1):
        if o is not None and not o.passed:
            print(f"EXPECTATION FAILED {_where(i, prop, args.props)}: {o.name or o.formula}: expected "
                  f"{o.expected}, got {o.got}", file=stream)
    if not failed:
        print(f"check --expect: all {len(checked)} expectations hold", file=stream)
    return 1 if failed else 0
