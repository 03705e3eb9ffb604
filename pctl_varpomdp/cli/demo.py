"""`pctl-varpomdp demo`: the driver-assistance pipeline of the paper, end to end.

1. Regenerate the shipped demonstrations (specs/driving/) from the simulator
   :mod:`pctl_varpomdp.examples.driving` with its fixed seed (an installed wheel
   has no specs/ directory; a test asserts the two are identical).
2. Learn the modes with the BP-AR-HMM.
3. Map learned modes to the simulator's labels by majority overlap with the
   ground-truth modes (possible only because the data are simulated; on real
   data labels come from ``learn --label``).
4. Build the interval VAR-POMDP (transitions per action with simultaneous
   confidence 1 - delta, conditional on the segmentation).
5. Check the property file on the model and on its one-action restrictions
   ("always apply action a"), and print learned vs true modes, the Hamming
   distance, and per property the verdict with its certified bracket.

Exit status 0 when the pipeline ran (whatever the verdicts), 2 on bad input.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

from pctl_varpomdp.errors import PctlVarpomdpError

ORDER = 1


def add_arguments(parser):
    parser.add_argument("--iterations", type=int, default=200, metavar="N", help="MCMC iterations per chain (default %(default)s)")
    parser.add_argument("--chains", type=int, default=2, metavar="C", help="independent MCMC chains, run in parallel (default %(default)s)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="seed of learning and checking (default %(default)s)")
    parser.add_argument("--out", metavar="DIR", help="write data, model.json (six demonstrations), segmentation.json "
                        "and model-more-data.json (after the extra demonstrations) here")
    parser.add_argument("--props", metavar="FILE.pctl", help="check these properties instead of driving.pctl")
    parser.add_argument("--delta", type=float, default=0.01, metavar="D",
                        help="transition intervals hold simultaneously with probability >= 1 - D, conditional on the "
                        "segmentation (default %(default)s)")
    parser.add_argument("--min-mode-rows", type=int, default=20, metavar="M",
                        help="merge learned modes used on fewer than M rows (0: keep all; default %(default)s)")
    parser.add_argument("--episodes", type=int, default=2000, metavar="N",
                        help="simulated episodes per PBVI policy evaluation (default %(default)s)")
    parser.add_argument("--max-time", type=float, default=90.0, metavar="SEC",
                        help="stop the sampler after SEC seconds even if iterations remain (default 90)")
    parser.add_argument("--more-data", type=int, default=50, metavar="M",
                        help="after the first check, collect the further demonstrations the projection asks for, up to "
                        "M times the first six in all, and check again (0: skip; default %(default)s)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the report")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")


def _fmt(x) -> str:
    return "   -  " if x is None else f"{x:6.4f}"


def _result_line(r) -> str:
    if r.error:
        return f"  {r.name or r.formula:<20} error: {r.error}"
    verdict = r.verdict if r.verdict is not None else f"{r.quantity or ''}=?"
    return (f"  {(r.name or ''):<20} {verdict:<10} [{_fmt(r.lower)}, {_fmt(r.upper)}]  est {_fmt(r.estimate)}"
            f"  conf {r.confidence if r.confidence is not None else '-'}  {r.formula}")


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


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def run(args) -> int:
    import numpy as np

    from pctl_varpomdp.checking import check_properties
    from pctl_varpomdp.examples import driving
    from pctl_varpomdp.examples.more_data import collect_until_decided
    from pctl_varpomdp.learning.data import load_demonstrations
    from pctl_varpomdp.learning.metrics import contingency, hamming_distance, majority_mapping, map_labels
    from pctl_varpomdp.learning.pipeline import (check_learning_options, diagnostics_text, fit_sampler,
                                                 learned_modes, model_from_fit)
    from pctl_varpomdp.model.intervals import DEFAULT_BOUND
    from pctl_varpomdp.learning.segmentation import make_segmentation, write_segmentation
    from pctl_varpomdp.logic import load_properties
    from pctl_varpomdp.model.io import save_model, validate_model
    from pctl_varpomdp.model.transforms import point_model, restrict

    check_learning_options(order=ORDER, iterations=args.iterations, chains=args.chains, delta=args.delta,
                           min_mode_rows=args.min_mode_rows, max_time=args.max_time, seed=args.seed, spell=_flag)
    if args.episodes < 1:
        raise PctlVarpomdpError(f"--episodes must be >= 1, got {args.episodes}")
    if args.more_data < 0:
        raise PctlVarpomdpError(f"--more-data must be >= 0 (0: no extra demonstrations), got {args.more_data}")
    if args.props and not Path(args.props).is_file():
        raise PctlVarpomdpError(f"--props {args.props!r}: no such property file")
    say = (lambda msg: None) if (args.quiet or args.json) else (lambda msg: print(msg, file=sys.stderr))
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="pctl-varpomdp-demo-") as tmp:
        out = Path(args.out) if args.out else Path(tmp)
        data_dir = out / "data"
        try:
            data_dir.mkdir(parents=True, exist_ok=True)
        except OSError as err:  # an existing file on the path, no permission, ...
            raise PctlVarpomdpError(f"--out {args.out}: cannot create {data_dir}: {err.strerror}") from None
        paths = driving.generate_dataset(data_dir)
        props_path = args.props or str(data_dir / "driving.pctl")
        pfile = load_properties(props_path)
        truth = driving.load_truth(data_dir)
        demos = load_demonstrations([str(p) for p in paths], order=ORDER, action_column="action")
        say(f"demo: learning modes from {len(paths)} demonstrations ({demos.num_rows} rows, {demos.dim} channels)")
        t0 = time.perf_counter()
        fit = fit_sampler(demos.series, order=ORDER, emission="ar", iterations=args.iterations,
                          chains=args.chains, seed=args.seed, max_time=args.max_time,
                          progress=not args.quiet and not args.json)
        if getattr(fit, "stopped_by_", None):   # Ctrl-C while sampling: the demo stops (learn would keep the run)
            raise KeyboardInterrupt
        learn_seconds = time.perf_counter() - t0
        raw = [np.asarray(z, dtype=int) for z in fit.segmentation_]
        modes = learned_modes(fit, demos, args.min_mode_rows)
        k = modes.num_modes
        learned = modes.segmentations
        true = [np.where(z >= 0, s["modes"], -1) for z, s in zip(learned, truth["series"])]
        table = contingency(true, learned, k, len(truth["modes"]))
        mapping = majority_mapping(table)
        labels = map_labels(mapping, truth["modes"], truth["labels"])
        hamming = float(hamming_distance(true, learned))
        hamming_raw = float(hamming_distance(true, raw))
        model = model_from_fit(fit, modes, demos, labels=labels, delta=args.delta, interval=DEFAULT_BOUND,
                               name="driving-learned", min_mode_rows=args.min_mode_rows,
                               extra_metadata={"label_mapping": "majority overlap with the simulator's ground truth",
                                               "iterations": args.iterations, "chains": args.chains,
                                               "seed": args.seed})
        validate_model(model)
        if args.out:
            save_model(model, out / "model.json")
            write_segmentation(make_segmentation(learned, demos.sources, demos.keys, num_modes=k),
                               out / "segmentation.json")
        check_kwargs = {"seed": args.seed, "episodes": args.episodes}
        say(f"demo: learned {k} modes in {learn_seconds:.1f} s; checking {len(pfile.properties)} properties "
            f"on the model, its point estimate and its {model.num_actions} one-action restrictions")
        t1 = time.perf_counter()
        results = check_properties(model, pfile, **check_kwargs)
        point_results = check_properties(point_model(model), pfile, **check_kwargs)
        per_action = {a: check_properties(restrict(model, i), pfile, **check_kwargs)
                      for i, a in enumerate(model.actions)}
        check_seconds = time.perf_counter() - t1
        more = None
        t2 = time.perf_counter()
        if args.more_data > 1:
            say("demo: collecting the further demonstrations the projection asks for")
            more = collect_until_decided(model, results, lambda m: check_properties(m, pfile, **check_kwargs),
                                         base_series=len(paths), seed=driving.DEFAULT_SEED,
                                         max_total=args.more_data, name="driving-learned-more-data")
            if args.out and more.final is not None:
                save_model(more.final.model, out / "model-more-data.json")
        more_seconds = time.perf_counter() - t2
    total = time.perf_counter() - started

    usage_true = np.bincount(np.concatenate([t[t >= 0] for t in true]), minlength=len(truth["modes"]))
    report = {
        "data": {"series": len(paths), "rows": demos.num_rows, "channels": list(demos.channels),
                 "actions": list(model.actions), "seed": truth["seed"]},
        "learning": {"num_modes": k, "true_num_modes": int((usage_true > 0).sum()), "hamming_distance": hamming,
                     "sampler_num_modes": modes.raw_num_modes, "sampler_hamming_distance": hamming_raw,
                     "min_mode_rows": args.min_mode_rows, "merged_modes": len(modes.merged),
                     "rows_reassigned": modes.moved_rows,
                     "iterations": args.iterations, "chains": args.chains, "seed": args.seed,
                     "seconds": round(learn_seconds, 2), "sampler_notes": list(getattr(fit, "notes_", ())),
                     "modes": [{"state": model.states[i], "true_mode": truth["modes"][j] if j >= 0 else None,
                                "rows": int(table[i].sum()),
                                "overlap": float(table[i, j] / max(table[i].sum(), 1)) if j >= 0 else 0.0}
                               for i, j in enumerate(mapping)],
                     "labels": {n: [model.states[i] for i in ids] for n, ids in labels.items()},
                     "label_mapping": "majority overlap with the simulator's ground truth"},
        "model": {"states": model.num_states, "actions": list(model.actions), "delta": model.delta,
                  "interval_bound": "beta-binomial mixture confidence sequence (valid at any number of visits), "
                                    "union bound over entries",
                  "guarantee": model.metadata["guarantee"],
                  "initial_belief": {s: float(p) for s, p in zip(model.states, model.initial_belief) if p > 0}},
        "properties": [r.to_json() for r in results],
        "point_model": [r.to_json() for r in point_results],
        "policies": {a: [r.to_json() for r in rs] for a, rs in per_action.items()},
        "more_data": None if more is None else more.to_json(),
        "seconds": {"learning": round(learn_seconds, 2), "checking": round(check_seconds, 2),
                    "more_data": round(more_seconds, 2), "total": round(total, 2)},
        "out": str(out) if args.out else None,
    }
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    print("VAR-POMDP demo: driver assistance (paper Sec. III), simulated demonstrations")
    print(f"data: {len(paths)} series, {demos.num_rows} rows, channels {', '.join(demos.channels)}; "
          f"actions {', '.join(model.actions)}")
    print(f"learning: BP-AR-HMM order {ORDER}, {args.iterations} iterations x {args.chains} chains, seed {args.seed}, "
          f"{learn_seconds:.1f} s; {diagnostics_text(fit)}")
    for note in getattr(fit, "notes_", ()):
        print(f"  note: {note}")
    print(f"modes: sampler {modes.raw_num_modes} (Hamming distance {hamming_raw:.3f}), true "
          f"{report['learning']['true_num_modes']}")
    if modes.merged:
        print(f"       {k} after merging the {len(modes.merged)} modes used on fewer than {args.min_mode_rows} rows "
              f"({modes.moved_rows} rows reassigned): Hamming distance {hamming:.3f}")
    print("       (normalised Hamming distance to the true modes after optimal one-to-one matching)")
    for m in report["learning"]["modes"]:
        print(f"  {m['state']:<4} -> {m['true_mode'] or '-':<15} ({m['rows']} rows, {100 * m['overlap']:.0f}% overlap)")
    print("labels (majority overlap with the ground truth): "
          + "; ".join(f"{n} = {{{', '.join(v)}}}" for n, v in report["learning"]["labels"].items()))
    print(f"model: {model.num_states} states, {model.num_actions} actions; conditional on the segmentation, the "
          f"transition intervals hold simultaneously with probability >= {1 - model.delta:g}")
    print("       (time-uniform beta-binomial intervals, valid at the random number of visits, union bound over all")
    print("       entries; segmentation errors are not covered).")
    print("       Exact bounds hold for every model inside the intervals; 'conf' = 1 - model delta - the check's")
    print("       own delta (0 when decided by exact bounds). Brackets are conditional on the segmentation and")
    print("       on the initial belief, an estimate from the first modes of the series.")
    print(f"properties ({props_path if args.props else 'driving.pctl'}) over all policies; exact bounds hold for "
          f"every model inside the intervals:")
    for r in results:
        print(_result_line(r))
    print("the same on the point estimate alone (intervals dropped; what more data would approach):")
    for r in point_results:
        print(_result_line(r))
    for a, rs in per_action.items():
        print(f"policy: always {a!r} (model restricted to this action)")
        for r in rs:
            print(_result_line(r))
    if more is not None:
        for line in more_data_lines(results, more, len(paths)):
            print(line)
    wrote = [f"{out}/model.json", f"{out}/segmentation.json"]
    if more is not None and more.final is not None:
        wrote.append(f"{out}/model-more-data.json")
    print(f"time: learning {learn_seconds:.1f} s, checking {check_seconds:.1f} s, more data {more_seconds:.1f} s, "
          f"total {total:.1f} s" + (f"; wrote {', '.join(wrote)}" if args.out else ""))
    return 0
