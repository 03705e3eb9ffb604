"""`pctl-varpomdp demo`: the driver-assistance pipeline of the paper, end to end.

The pipeline is :func:`pctl_varpomdp.examples.demo.run_demo` (regenerate the shipped demonstrations,
learn the modes, map them to the simulator's labels, build the interval VAR-POMDP, check the property
file on it, its point estimate and its one-action restrictions, then collect the further data the
projection asks for); this module parses the options and prints the :class:`DemoReport`.

Exit status 0 when the pipeline ran (whatever the verdicts), 2 on bad input.
"""

from __future__ import annotations

import json
import sys

from pctl_varpomdp.errors import PctlVarpomdpError
from pctl_varpomdp.learning.options import as_flags

# the demo's own settings; the learning ones are the LearnOptions fields of the same name
_DEMO_NAMES = ("episodes", "more_data", "props", "out")


def add_arguments(parser):
    parser.add_argument("--iterations", type=int, metavar="N", help="MCMC iterations per chain (default 200)")
    parser.add_argument("--chains", type=int, metavar="C", help="independent MCMC chains, run in parallel (default 2)")
    parser.add_argument("--seed", type=int, metavar="S", help="seed of learning and checking (default 0)")
    parser.add_argument("--out", metavar="DIR", help="write data, model.json (six demonstrations), segmentation.json "
                        "and model-more-data.json (after the extra demonstrations) here")
    parser.add_argument("--props", metavar="FILE.pctl", help="check these properties instead of driving.pctl")
    parser.add_argument("--delta", type=float, metavar="D",
                        help="transition intervals hold simultaneously with probability >= 1 - D, conditional on the "
                        "segmentation (default 0.01)")
    parser.add_argument("--min-mode-rows", type=int, metavar="M",
                        help="merge learned modes used on fewer than M rows (0: keep all; default 20)")
    parser.add_argument("--episodes", type=int, metavar="N",
                        help="simulated episodes per PBVI policy evaluation (default 2000)")
    parser.add_argument("--max-time", type=float, metavar="SEC",
                        help="stop the sampler after SEC seconds even if iterations remain (default 90)")
    parser.add_argument("--more-data", type=int, metavar="M",
                        help="after the first check, collect the further demonstrations the projection asks for, up to "
                        "M times the first six in all, and check again (0: skip; default 50)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the report")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")


def demo_options(args):
    """The :class:`DemoOptions` given on the command line (None: the demo's default); a bad value is
    one message naming its flag."""
    from pctl_varpomdp.examples.demo import DEMO_LEARNING, DemoOptions

    learning = {n: getattr(args, n) for n in ("iterations", "chains", "seed", "delta", "min_mode_rows", "max_time")
                if getattr(args, n) is not None}
    own = {n: getattr(args, n) for n in _DEMO_NAMES if getattr(args, n) is not None}
    try:
        return DemoOptions(learning=DEMO_LEARNING.with_(**learning), **own)
    except PctlVarpomdpError as err:
        raise PctlVarpomdpError(as_flags(str(err), _DEMO_NAMES)) from None


def run(args) -> int:
    from pctl_varpomdp.examples.demo import run_demo

    options = demo_options(args)
    quiet = args.quiet or args.json
    say = (lambda msg: None) if quiet else (lambda msg: print(msg, file=sys.stderr))
    try:
        report = run_demo(options, say=say, progress=not quiet)
    except PctlVarpomdpError as err:
        raise PctlVarpomdpError(as_flags(str(err), _DEMO_NAMES)) from None
    if args.json:
        print(json.dumps(report.to_json(), indent=1))
    else:
        _print_learning(report)
        _print_checks(report)
    return 0


def _print_learning(report) -> None:
    from pctl_varpomdp.learning.pipeline import diagnostics_text

    opts, modes, model, fit = report.options.learning, report.modes, report.model, report.fit
    print("VAR-POMDP demo: driver assistance (paper Sec. III), simulated demonstrations")
    print(f"data: {len(report.paths)} series, {report.demos.num_rows} rows, channels {', '.join(report.demos.channels)}; "
          f"actions {', '.join(model.actions)}")
    print(f"learning: BP-AR-HMM order {opts.order}, {opts.iterations} iterations x {opts.chains} chains, seed "
          f"{opts.seed}, {report.seconds['learning']:.1f} s; {diagnostics_text(fit)}")
    for note in getattr(fit, "notes_", ()):
        print(f"  note: {note}")
    print(f"modes: sampler {modes.raw_num_modes} (Hamming distance {report.hamming_raw:.3f}), true "
          f"{report.true_num_modes}")
    if modes.merged:
        print(f"       {modes.num_modes} after merging the {len(modes.merged)} modes used on fewer than "
              f"{opts.min_mode_rows} rows ({modes.moved_rows} rows reassigned): Hamming distance {report.hamming:.3f}")
    print("       (normalised Hamming distance to the true modes after optimal one-to-one matching)")
    for m in report.mode_rows():
        print(f"  {m['state']:<4} -> {m['true_mode'] or '-':<15} ({m['rows']} rows, {100 * m['overlap']:.0f}% overlap)")
    print("labels (majority overlap with the ground truth): "
          + "; ".join(f"{n} = {{{', '.join(model.states[i] for i in ids)}}}" for n, ids in report.labels.items()))
    print(f"model: {model.num_states} states, {model.num_actions} actions; conditional on the segmentation, the "
          f"transition intervals hold simultaneously with probability >= {1 - model.delta:g}")
    print("       (time-uniform beta-binomial intervals, valid at the random number of visits, union bound over all")
    print("       entries; segmentation errors are not covered).")
    print("       Exact bounds hold for every model inside the intervals; 'conf' = 1 - model delta - the check's")
    print("       own delta (0 when decided by exact bounds). Brackets are conditional on the segmentation and")
    print("       on the initial belief, an estimate from the first modes of the series.")


def _print_checks(report) -> None:
    print(f"properties ({report.props_name}) over all policies; exact bounds hold for every model inside the "
          "intervals:")
    for r in report.results:
        print(_result_line(r))
    print("the same on the point estimate alone (intervals dropped; what more data would approach):")
    for r in report.point_results:
        print(_result_line(r))
    for a, rs in report.per_action.items():
        print(f"policy: always {a!r} (model restricted to this action)")
        for r in rs:
            print(_result_line(r))
    if report.more is not None:
        for line in more_data_lines(report.results, report.more, len(report.paths)):
            print(line)
    out = report.options.out
    wrote = [f"{out}/model.json", f"{out}/segmentation.json"]
    if report.more is not None and report.more.final is not None:
        wrote.append(f"{out}/model-more-data.json")
    s = report.seconds
    print(f"time: learning {s['learning']:.1f} s, checking {s['checking']:.1f} s, more data {s['more_data']:.1f} s, "
          f"total {s['total']:.1f} s" + (f"; wrote {', '.join(wrote)}" if out else ""))


def _fmt(x) -> str:
    return "   -  " if x is None else f"{x:6.4f}"


def _result_line(r) -> str:
    if r.error:
        return f"  {r.name or r.formula:<20} error: {r.error}"
    verdict = r.verdict if r.verdict is not None else f"{r.quantity or ''}=?"
    return (f"  {(r.name or ''):<20} {verdict:<10} [{_fmt(r.lower)}, {_fmt(r.upper)}]  est {_fmt(r.estimate)}"
            f"  conf {r.confidence if r.confidence is not None else '-'}"
            f"  bracket conf {r.bracket_confidence if r.bracket_confidence is not None else '-'}  {r.formula}")


def more_data_lines(first, more, base_series: int) -> list[str]:
    """The report's "how much more data" part: the projection of every unknown verdict, each round, and
    which verdicts changed."""
    from pctl_varpomdp.checking.data_needed import NOT_A_GUARANTEE

    lines = ["how much more data (projection: m x today's transition counts at the same frequencies; "
             "not a guarantee):"]
    unknown = [r for r in first if r.error is None and r.verdict == "unknown"]
    for r in unknown:
        need = r.details.get("data_needed", "n/a")
        text = "none up to 100x" if need is None else (f"{need}x" if need != "n/a" else "not projected")
        lines.append(f"  {(r.name or r.formula):<20} unknown    data needed: {text}")
        note = r.details.get("data_needed_note")
        if note and need is None:
            lines.append(f"  {'':<20} ({note.replace('; ' + NOT_A_GUARANTEE, '')})")
    if not unknown:
        lines.append("  (no unknown verdict)")
    for i, rnd in enumerate(more.rounds, start=1):
        lines.append(f"more data, round {i}: {rnd.reason}; simulated {rnd.demonstrations} further demonstrations, "
                     f"segmented with the learned modes (Viterbi, no new sampler run), {rnd.transitions} "
                     f"transitions recounted; now {rnd.total_multiple * base_series} demonstrations "
                     f"({rnd.total_multiple}x):")
        for r in rnd.results:
            lines.append(_result_line(r))
    lines.append(f"more data: stopped because {more.stopped}")
    for old in first:
        key = old.name or old.formula
        for rnd in more.rounds:
            new = next((r for r in rnd.results if (r.name or r.formula) == key), None)
            if new is not None and new.verdict != old.verdict:
                lines.append(f"  {key:<20} {old.verdict} -> {new.verdict} with {rnd.total_multiple}x the data, "
                             f"bracket [{_fmt(new.lower)}, {_fmt(new.upper)}]")
                break
    return lines
