"""`pctl-varpomdp learn DATA... --order R --out MODEL.json`: demonstrations -> interval VAR-POMDP.

Loads the series (CSV or .npz, see :mod:`pctl_varpomdp.learning.data`), fits the
BP-AR-HMM, writes the segmentation (``--segmentation``) and the model built by
:func:`pctl_varpomdp.learning.build.build_model`, and prints a short summary.
"""

from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass
import time
from pathlib import Path

from pctl_varpomdp.errors import OptionalDependencyError, PctlVarpomdpError

_LABEL = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*=\s*(.*)$")


def add_arguments(parser):
    parser.add_argument("data", nargs="+", metavar="DATA", help="CSV files (one series each) or one .npz")
    parser.add_argument("--order", type=int, required=True, metavar="R", help="AR order r")
    parser.add_argument("--out", required=True, metavar="MODEL.json", help="model file to write (.json or .npz)")
    parser.add_argument("--segmentation", metavar="SEG.json", help="also write the learned segmentation here")
    parser.add_argument("--given-segmentation", metavar="SEG.json", help="skip the sampler: use this "
                        "segmentation and fit each mode's AR parameters by least squares")
    parser.add_argument("--iterations", type=int, default=300, metavar="N", help="MCMC iterations per chain (default %(default)s)")
    parser.add_argument("--chains", type=int, default=2, metavar="C", help="independent MCMC chains, run in parallel (default %(default)s)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="sampler seed (default %(default)s)")
    parser.add_argument("--emission", choices=("ar", "gaussian"), default="ar",
                        help="AR(r) emissions (default) or Gaussian (the HMM baseline)")
    parser.add_argument("--action-column", metavar="NAME", help="CSV column holding the robot's action "
                        "(a header name or a 0-based index); excluded from the observations")
    parser.add_argument("--label", action="append", default=[], metavar="NAME=MODE,...",
                        help="label learned modes (ids 0.. or m0..), repeatable, e.g. --label off_lane=2,3")
    parser.add_argument("--delta", type=float, default=0.01, metavar="D",
                        help="all transition intervals hold simultaneously with probability >= 1 - D, conditional on "
                        "the segmentation (default %(default)s)")
    parser.add_argument("--interval", choices=("binomial", "hoeffding-anytime", "hoeffding"),
                        default="binomial", help="confidence interval formula for the transitions (default %(default)s: exact "
                        "Clopper-Pearson, union bound over entries and sample sizes)")
    parser.add_argument("--min-mode-rows", type=int, default=0, metavar="M",
                        help="merge modes used on fewer than M rows into their best-fitting kept mode "
                        "(fewer, better-estimated states; default 0: keep all)")
    parser.add_argument("--plot", metavar="FILE.png", help="plot AR-HMM and Gaussian-HMM segmentations")
    parser.add_argument("--max-time", type=float, metavar="SEC",
                        help="stop the sampler after SEC seconds (default: the sampler's own limit, 240 s)")
    parser.add_argument("--quiet", action="store_true", help="no progress or summary output")


def parse_labels(items) -> dict[str, list[int]]:
    """``["off_lane=2,3", "safe=m0"]`` -> ``{"off_lane": [2, 3], "safe": [0]}`` (ranges checked later)."""
    labels: dict[str, list[int]] = {}
    for item in items:
        match = _LABEL.match(item)
        if not match:
            raise PctlVarpomdpError(f"--label {item!r}: expected NAME=MODE,... (e.g. off_lane=2,3)")
        name, rest = match.groups()
        ids = []
        for tok in filter(None, (t.strip() for t in rest.split(","))):
            digits = tok[1:] if tok[:1] == "m" else tok
            if not digits.isdigit():
                raise PctlVarpomdpError(f"--label {item!r}: {tok!r} is not a mode id (0, 1, ... or m0, m1, ...)")
            ids.append(int(digits))
        if not ids:
            raise PctlVarpomdpError(f"--label {item!r}: no modes listed after '='")
        labels.setdefault(name, []).extend(ids)
    return labels


def check_options(args) -> None:
    if args.order < 0:
        raise PctlVarpomdpError(f"--order must be >= 0, got {args.order}")
    if args.order == 0 and args.emission == "ar" and not args.given_segmentation:
        raise PctlVarpomdpError("--order 0 has no lags: use --order 1 (or more) for AR modes, or "
                                "--emission gaussian for zero-lag modes")
    check_sampler_options(args)
    if not str(args.out).lower().endswith((".json", ".npz")):
        raise PctlVarpomdpError(f"--out {args.out!r}: the model file must end in .json or .npz")
    for option, path in (("--out", args.out), ("--segmentation", args.segmentation), ("--plot", args.plot)):
        check_output_path(option, path)


def check_output_path(option: str, path) -> None:
    """Fail before sampling (not after minutes of it) when ``path`` cannot be written."""
    if path is None:
        return
    target = Path(path)
    if target.is_dir():
        raise PctlVarpomdpError(f"{option} {str(path)!r} is a directory; give a file name")
    parent = target.parent
    if not parent.is_dir():
        raise PctlVarpomdpError(f"{option} {str(path)!r}: directory {str(parent)!r} does not exist; create it first")


def check_sampler_options(args) -> None:
    """Options shared by ``learn`` and ``demo``."""
    if args.iterations < 1:
        raise PctlVarpomdpError(f"--iterations must be >= 1, got {args.iterations}")
    if args.chains < 1:
        raise PctlVarpomdpError(f"--chains must be >= 1, got {args.chains}")
    if not 0.0 < args.delta < 1.0:
        raise PctlVarpomdpError(f"--delta must be in (0, 1), got {args.delta}")
    if args.min_mode_rows < 0:
        raise PctlVarpomdpError(f"--min-mode-rows must be >= 0, got {args.min_mode_rows}")
    if args.max_time is not None and not (math.isfinite(args.max_time) and args.max_time > 0):
        raise PctlVarpomdpError(f"--max-time must be a positive number of seconds, got {args.max_time}")
    if args.seed < 0:
        raise PctlVarpomdpError(f"--seed must be >= 0, got {args.seed}")


def require_matplotlib() -> None:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise OptionalDependencyError("--plot needs matplotlib: pip install 'pctl_varpomdp[plot]'") from None


def fit_sampler(series, *, order, emission, iterations, chains, seed, max_time=None, progress=False,
                command="learn"):
    """Fit the BP-AR-HMM with the CLI's options (``max_time`` None: the sampler's default limit);
    the sampler's warnings (e.g. the time limit was reached) become one stderr line each."""
    import warnings

    from pctl_varpomdp.learning.bparhmm import BpArHmm

    kwargs = dict(order=order, emission=emission, n_iter=iterations, n_chains=chains, seed=seed,
                  progress=progress)
    if max_time is not None:
        kwargs["max_time"] = max_time
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = BpArHmm(**kwargs).fit(list(series))
    for w in caught:
        print(f"pctl-varpomdp {command}: warning: {w.message}", file=sys.stderr)
    return fit


@dataclass(frozen=True, eq=False)
class GivenFit:
    """Fitted-sampler look-alike for a user-supplied segmentation (least-squares modes)."""

    segmentation_: list
    num_modes_: int
    lags_: object
    offsets_: object
    covs_: object
    preprocessing_: dict


def fit_given(path, demos, order, emission) -> GivenFit:
    """Read SEG.json, check it matches the data, fit each mode by least squares."""
    import numpy as np

    from pctl_varpomdp.learning.build import fit_modes
    from pctl_varpomdp.learning.segmentation import read_segmentation

    seg = read_segmentation(path)
    if len(seg.modes) != len(demos.series):
        raise PctlVarpomdpError(f"{path}: {len(seg.modes)} series, but {len(demos.series)} data series were given")
    for i, (z, y) in enumerate(zip(seg.modes, demos.series)):
        if len(z) != len(y):
            raise PctlVarpomdpError(f"{path}: series[{i}] has {len(z)} modes, but {demos.describe(i)} has "
                                    f"{len(y)} rows")
    r = 0 if emission == "gaussian" else order
    try:
        lags, offsets, covs = fit_modes(demos.series, seg.modes, r, seg.num_modes)
    except PctlVarpomdpError as err:
        raise PctlVarpomdpError(f"{path}: {err}; relabel its rows, or learn with --min-mode-rows to merge "
                                "small modes") from None
    if r == 0:
        lags = np.zeros((seg.num_modes, 0, demos.dim, demos.dim))
    return GivenFit(segmentation_=list(seg.modes), num_modes_=seg.num_modes, lags_=lags, offsets_=offsets,
                    covs_=covs, preprocessing_={"segmentation": str(path), "fit": "least squares per mode"})


@dataclass(frozen=True, eq=False)
class LearnedModes:
    """Segmentation and mode parameters after optional merging of small modes."""

    segmentations: list
    lags: object
    offsets: object
    covs: object
    raw_num_modes: int
    merged: tuple = ()
    moved_rows: int = 0

    @property
    def num_modes(self) -> int:
        return int(self.lags.shape[0])


def learned_modes(fit, demos, min_mode_rows: int = 0) -> LearnedModes:
    """The sampler's modes, with modes of fewer than ``min_mode_rows`` rows merged away."""
    import numpy as np

    from pctl_varpomdp.learning.build import merge_small_modes

    segs = [np.asarray(z, dtype=int) for z in fit.segmentation_]
    raw = int(fit.num_modes_)
    if min_mode_rows <= 1:
        return LearnedModes(segs, np.asarray(fit.lags_), np.asarray(fit.offsets_), np.asarray(fit.covs_), raw)
    res = merge_small_modes(demos.series, segs, fit.lags_, fit.offsets_, fit.covs_, min_mode_rows)
    return LearnedModes(res.segmentations, res.lags, res.offsets, res.covs, raw,
                        tuple(int(i) for i in res.merged), res.moved_rows)


def model_from_fit(fit, modes: LearnedModes, demos, *, labels, delta, interval, name, min_mode_rows=0,
                   extra_metadata=None):
    """Build the interval VAR-POMDP from the (merged) learned modes and the demonstrations."""
    from pctl_varpomdp.checking.result import json_safe
    from pctl_varpomdp.learning.build import build_model

    meta = {
        "num_modes": modes.num_modes,
        "sampler_num_modes": modes.raw_num_modes,
        "preprocessing": json_safe(getattr(fit, "preprocessing_", {})),
        "channels": list(demos.channels),
        "dropped_channels": list(demos.dropped_channels),
    }
    if modes.merged:
        meta["merged_small_modes"] = {
            "min_rows": int(min_mode_rows), "sampler_modes_merged": list(modes.merged),
            "rows_reassigned": int(modes.moved_rows),
            "rule": "each run of rows of a dropped mode goes to the kept mode with the largest AR "
                    "log-likelihood over the run; kept modes keep their parameters and order"}
    meta.update(extra_metadata or {})
    return build_model(lags=modes.lags, offsets=modes.offsets, covs=modes.covs,
                       segmentations=modes.segmentations, series=demos.series, actions=demos.actions,
                       action_names=demos.action_names, labels=labels, delta=delta, bound=interval,
                       sources=[demos.describe(i) for i in range(len(demos.series))], name=name,
                       metadata=meta)


def diagnostics_text(fit) -> str:
    """One line with R-hat / ESS of the sampler's diagnostics (whatever keys it provides)."""
    parts = []
    for title, values in (("R-hat", getattr(fit, "rhat_", {})), ("ESS", getattr(fit, "ess_", {}))):
        for key, value in (values or {}).items():
            try:
                parts.append(f"{title}({key}) = {float(value):.3g}")
            except (TypeError, ValueError):
                continue
    return ", ".join(parts) if parts else "no diagnostics"


def final_log_prob(fit) -> float | None:
    import numpy as np

    trace = getattr(fit, "log_prob_trace_", None)
    if trace is None:
        return None
    trace = np.asarray(trace, dtype=float)
    if trace.size == 0:
        return None
    best = int(getattr(fit, "best_chain_", 0) or 0)
    row = trace[best] if trace.ndim == 2 else trace
    row = row[np.isfinite(row)]
    return float(row[-1]) if row.size else None


def run(args) -> int:
    import numpy as np

    from pctl_varpomdp.learning.data import load_demonstrations
    from pctl_varpomdp.learning.segmentation import make_segmentation, write_segmentation
    from pctl_varpomdp.model.io import save_model, validate_model

    check_options(args)
    labels = parse_labels(args.label)
    if args.plot:
        require_matplotlib()
    demos = load_demonstrations(args.data, order=args.order, action_column=args.action_column)
    for warning in demos.warnings:
        print(f"pctl-varpomdp learn: warning: {warning}", file=sys.stderr)
    start = time.perf_counter()
    if args.given_segmentation:
        fit = fit_given(args.given_segmentation, demos, args.order, args.emission)
    else:
        fit = fit_sampler(demos.series, order=args.order, emission=args.emission, iterations=args.iterations,
                          chains=args.chains, seed=args.seed, max_time=args.max_time, progress=not args.quiet)
    elapsed = time.perf_counter() - start
    modes = learned_modes(fit, demos, args.min_mode_rows)
    k = modes.num_modes
    for name, ids in labels.items():
        bad = [i for i in ids if i >= k]
        if bad:
            raise PctlVarpomdpError(f"--label {name}=...: mode {bad[0]} does not exist; the sampler used "
                                    f"{k} modes (0..{k - 1}); see the segmentation for which is which")
    model = model_from_fit(fit, modes, demos, labels=labels, delta=args.delta, interval=args.interval,
                           name=Path(args.out).stem, min_mode_rows=args.min_mode_rows,
                           extra_metadata={"emission": args.emission, "iterations": args.iterations,
                                           "chains": args.chains, "seed": args.seed})
    validate_model(model)
    save_model(model, args.out)
    seg = make_segmentation(modes.segmentations, demos.sources, demos.keys, num_modes=k)
    if args.segmentation:
        write_segmentation(seg, args.segmentation)
    if args.plot:
        from pctl_varpomdp.plotting import plot_segmentations

        base = fit_sampler(demos.series, order=args.order, emission="gaussian", iterations=args.iterations,
                           chains=args.chains, seed=args.seed, max_time=args.max_time, progress=not args.quiet)
        plot_segmentations(args.plot, list(demos.series),
                           {f"AR({args.order})-HMM ({k} modes)": list(modes.segmentations),
                            f"Gaussian HMM ({int(base.num_modes_)} modes)": list(base.segmentation_)},
                           title="BP-AR-HMM segmentations")
    if not args.quiet:
        usage = np.bincount(np.concatenate([z[z >= 0] for z in seg.modes]), minlength=k)
        lengths = sorted({len(y) for y in demos.series})
        span = f"{lengths[0]}" if len(lengths) == 1 else f"{lengths[0]}-{lengths[-1]}"
        print(f"learned {k} modes from {len(demos.series)} series ({demos.num_rows} rows, {span} per series, "
              f"{demos.dim} channels) in {elapsed:.1f} s")
        print("  rows per mode: " + ", ".join(f"m{i}={c}" for i, c in enumerate(usage)))
        if modes.merged:
            print(f"  merged {len(modes.merged)} of the sampler's {modes.raw_num_modes} modes (fewer than "
                  f"{args.min_mode_rows} rows; {modes.moved_rows} rows reassigned to their best-fitting mode)")
        if args.given_segmentation:
            print(f"  segmentation given ({args.given_segmentation}); modes fitted by least squares, "
                  f"emission {args.emission}")
        else:
            lp = final_log_prob(fit)
            print(f"  emission: {args.emission}, order {model.observations.order}, {args.iterations} iterations x {args.chains} "
                  f"chains, seed {args.seed}" + (f", final log prob {lp:.1f}" if lp is not None else ""))
            print(f"  diagnostics: {diagnostics_text(fit)}")
            for note in getattr(fit, "notes_", ()):
                print(f"  note: {note}")
        prep = getattr(fit, "preprocessing_", None)
        if prep:
            print(f"  preprocessing: {_short(prep)}")
        if demos.dropped_channels:
            print(f"  dropped constant channels: {', '.join(demos.dropped_channels)}")
        print(f"  actions: {', '.join(model.actions)}; transition intervals: {args.interval}, "
              f"simultaneous confidence {1 - args.delta:g} (conditional on the segmentation)")
        unobserved = model.metadata.get("unobserved_rows", [])
        if unobserved:
            pairs = ", ".join(f"{u['state']} under {u['action']}" for u in unobserved[:5])
            more = f" and {len(unobserved) - 5} more" if len(unobserved) > 5 else ""
            print(f"  never observed (vacuous intervals [0, 1]): {pairs}{more}")
        if labels:
            print("  labels: " + "; ".join(f"{n} = {', '.join(f'm{i}' for i in ids)}" for n, ids in labels.items()))
        print(f"wrote {args.out}" + (f", {args.segmentation}" if args.segmentation else "")
              + (f", {args.plot}" if args.plot else ""))
    return 0


def _short(prep) -> str:
    """Compact description of the sampler's preprocessing dict (no long arrays)."""
    out = []
    for key, value in dict(prep).items():
        if hasattr(value, "__len__") and not isinstance(value, str) and len(value) > 3:
            continue
        out.append(f"{key}={value}")
    return ", ".join(out) if out else "recorded in the model metadata"
