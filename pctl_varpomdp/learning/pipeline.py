"""Demonstrations -> interval VAR-POMDP and segmentation, in one call or step by step.

:func:`learn_model` is the one-call form (what ``pctl-varpomdp learn`` does);
:func:`learn` returns every intermediate a report needs (the sampler's fit, the
modes after merging small ones, the model, the segmentation).  The steps are
public so that a caller can stop after any of them:

Every setting is a field of :class:`~pctl_varpomdp.learning.options.LearnOptions`.

1. :func:`fit_sampler` (BP-AR-HMM) or :func:`fit_given` (a given segmentation,
   modes fitted by least squares);
2. :func:`learned_modes`: modes used on fewer than ``min_mode_rows`` rows merged
   into their best-fitting kept mode;
3. :func:`model_from_fit`: interval transitions per action, labels, initial
   belief and history (:func:`pctl_varpomdp.learning.build.build_model`).

The transition intervals are conditional on the segmentation: they account for
finite data, not for segmentation errors.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from pctl_varpomdp.errors import LabelError, PctlVarpomdpError
from pctl_varpomdp.learning.bparhmm import BpArHmm
from pctl_varpomdp.learning.build import build_model, fit_modes, merge_small_modes
from pctl_varpomdp.learning.data import Demonstrations
from pctl_varpomdp.learning.options import Emission, IntervalBound, LearnOptions
from pctl_varpomdp.learning.segmentation import Segmentation, make_segmentation, modes_for, read_segmentation
from pctl_varpomdp.model.varpomdp import VarPomdp
from pctl_varpomdp.serialise import json_safe


def fit_sampler(series: Sequence[np.ndarray], options: LearnOptions, *, progress: bool = False, executor=None):
    """Fit the BP-AR-HMM with ``options``; a time limit or signal that stops it early is a
    :class:`~pctl_varpomdp.errors.ConvergenceWarning`."""
    return BpArHmm.from_options(options, progress=progress, executor=executor).fit(list(series))


@dataclass(frozen=True, eq=False)
class GivenFit:
    """The fitted-sampler attributes :func:`learned_modes` and :func:`model_from_fit` read,
    for a user-supplied segmentation (least-squares modes)."""

    segmentation_: list
    num_modes_: int
    lags_: object
    offsets_: object
    covs_: object
    preprocessing_: dict


def fit_given(path, demos: Demonstrations, order: int, emission: Emission) -> GivenFit:
    """Read SEG.json at ``path``, check it matches the data, fit each mode by least squares."""
    seg = read_segmentation(path)
    modes = modes_for(seg, demos.sources if demos.from_files else None, demos.keys, str(path))
    for i, (z, y) in enumerate(zip(modes, demos.series)):
        if len(z) != len(y):
            raise PctlVarpomdpError(f"{path}: the series of {demos.describe(i)} has {len(z)} modes, but the data "
                                    f"has {len(y)} rows")
    r = 0 if emission == "gaussian" else order
    try:
        lags, offsets, covs = fit_modes(demos.series, modes, r, seg.num_modes)
    except PctlVarpomdpError as err:
        raise PctlVarpomdpError(f"{path}: {err}; relabel its rows, or learn with a minimum number of rows "
                                "per mode (--min-mode-rows) to merge small modes") from None
    if r == 0:
        lags = np.zeros((seg.num_modes, 0, demos.dim, demos.dim))
    return GivenFit(segmentation_=list(modes), num_modes_=seg.num_modes, lags_=lags, offsets_=offsets,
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


def learned_modes(fit, demos: Demonstrations, min_mode_rows: int = 0) -> LearnedModes:
    """The fit's modes, with modes of fewer than ``min_mode_rows`` rows merged away."""
    segs = [np.asarray(z, dtype=int) for z in fit.segmentation_]
    raw = int(fit.num_modes_)
    if min_mode_rows <= 1:
        return LearnedModes(segs, np.asarray(fit.lags_), np.asarray(fit.offsets_), np.asarray(fit.covs_), raw)
    res = merge_small_modes(demos.series, segs, fit.lags_, fit.offsets_, fit.covs_, min_mode_rows)
    return LearnedModes(res.segmentations, res.lags, res.offsets, res.covs, raw,
                        tuple(int(i) for i in res.merged), res.moved_rows)


def label_problem(labels: Mapping[str, Sequence[int]], num_modes: int, source: str = "the sampler used"
                  ) -> str | None:
    """The message for the first label naming a mode that was not learned, else None; ``source``
    says where the modes came from (``"the segmentation seg.json has"`` for a given one)."""
    for name, ids in labels.items():
        bad = [i for i in ids if not 0 <= i < num_modes]
        if bad:
            return (f"label {name}=...: mode {bad[0]} does not exist; {source} {num_modes} modes "
                    f"(0..{num_modes - 1}); see the segmentation for which is which")
    return None


def model_from_fit(fit, modes: LearnedModes, demos: Demonstrations, *, labels, delta: float,
                   interval: IntervalBound, name: str, min_mode_rows: int = 0, extra_metadata=None) -> VarPomdp:
    """Build the interval VAR-POMDP from the (merged) learned modes and the demonstrations."""
    meta = {
        "num_modes": modes.num_modes,
        "sampler_num_modes": modes.raw_num_modes,
        "preprocessing": json_safe(getattr(fit, "preprocessing_", {})),
        "channels": list(demos.channels),
        "dropped_channels": list(demos.dropped_channels),
    }
    if getattr(fit, "diagnostics_", None):
        meta["diagnostics"] = json_safe(fit.diagnostics_)
    if hasattr(fit, "init_features_"):
        meta["init_features"] = int(fit.init_features_)      # the start actually used (None resolved)
    if modes.merged:
        meta["merged_small_modes"] = {
            "min_rows": int(min_mode_rows), "sampler_modes_merged": list(modes.merged),
            "rows_reassigned": int(modes.moved_rows),
            "rule": "each run of rows of a dropped mode goes to the kept mode with the largest AR "
                    "log-likelihood over the run; kept modes keep their parameters and order"}
    notes = list(getattr(fit, "notes_", ()))
    if notes:   # e.g. stopped by SIGINT or by max_time: the model says so, not only the terminal
        meta["notes"] = notes
    if getattr(fit, "stopped_by_", None):
        meta["stopped_by"] = fit.stopped_by_
    meta.update(extra_metadata or {})
    return build_model(lags=modes.lags, offsets=modes.offsets, covs=modes.covs,
                       segmentations=modes.segmentations, series=demos.series, actions=demos.actions,
                       action_names=demos.action_names, labels=labels, delta=delta, bound=interval,
                       sources=[demos.describe(i) for i in range(len(demos.series))], name=name,
                       metadata=meta)


def diagnostics_text(fit) -> str:
    """One line with R-hat / ESS of the sampler's diagnostics (whatever keys it provides)."""
    diag = getattr(fit, "diagnostics_", None)
    if diag:
        return diag["summary"]
    parts = []
    for title, values in (("R-hat", getattr(fit, "rhat_", {})), ("ESS", getattr(fit, "ess_", {}))):
        for key, value in (values or {}).items():
            try:
                parts.append(f"{title}({key}) = {float(value):.3g}")
            except (TypeError, ValueError):
                continue
    return ", ".join(parts) if parts else "no diagnostics"


def final_log_prob(fit) -> float | None:
    """Last finite log joint probability of the best chain (None without a trace)."""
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


@dataclass(frozen=True, eq=False)
class Learned:
    """Everything :func:`learn` produced: the fit (sampler or :class:`GivenFit`), the modes after
    merging, the model, the segmentation, the fitting time in seconds and, when asked for, the
    segmentations of the Gaussian-HMM baseline (a second sampler run on the same data)."""

    fit: object
    modes: LearnedModes
    model: VarPomdp
    segmentation: Segmentation
    seconds: float
    baseline: list | None = None    # the Gaussian-HMM baseline's segmentations, when asked for


def _as_demonstrations(series) -> Demonstrations:
    if isinstance(series, Demonstrations):
        return series
    arrays = tuple(np.asarray(y, dtype=float) for y in series)
    if not arrays or any(y.ndim != 2 for y in arrays) or len({y.shape[1] for y in arrays}) != 1:
        raise PctlVarpomdpError("series: give a Demonstrations object (learning.load_demonstrations) or a "
                                "non-empty list of (T, n) arrays with the same n")
    n = arrays[0].shape[1]
    return Demonstrations(series=arrays, actions=None, action_names=("a",),
                          sources=tuple(f"series[{i}]" for i in range(len(arrays))), keys=(None,) * len(arrays),
                          channels=tuple(f"y{j}" for j in range(n)), from_files=False)


def learn(series, options: LearnOptions | None = None, *, name: str = "", extra_metadata: Mapping | None = None,
          progress: bool = False, baseline: bool = False, stop=None, executor=None, **settings) -> Learned:
    """Learn an interval VAR-POMDP from ``series`` (a :class:`Demonstrations` or a list of
    (T, n) arrays without actions) with ``options`` (default :class:`LearnOptions`) and any
    ``settings`` by name over them (``learn(series, order=1, iterations=50)``); the options'
    ``given_segmentation`` (a SEG.json path) skips the sampler.  ``baseline`` also fits the
    Gaussian-HMM baseline (the paper's comparison) unless ``stop`` (a :func:`.workers.stop_on_signals`
    handle) says a signal came; ``executor`` runs the chains (None: local processes, :mod:`.workers`).

    A label naming a mode that was not learned raises :class:`LabelError` carrying the complete,
    unlabelled result (the sampler's work is not lost); with ``given_segmentation`` (no sampler
    ran) it is a plain PctlVarpomdpError naming the segmentation's modes.  SIGINT / SIGTERM during sampling stop
    the chains with their best samples so far (:mod:`.workers`); the model's ``metadata.notes``
    and ``metadata.stopped_by`` then say so."""
    options = (options or LearnOptions()).with_(**settings)
    demos = _as_demonstrations(series)
    labels = options.label_map()
    start = time.perf_counter()
    if options.given_segmentation is not None:
        fit = fit_given(options.given_segmentation, demos, options.order, options.emission)
    else:
        fit = fit_sampler(demos.series, options, progress=progress, executor=executor)
    seconds = time.perf_counter() - start
    base = None
    if baseline and not (stop is not None and stop.requested):
        base = list(fit_sampler(demos.series, options.with_(emission="gaussian"), progress=progress,
                                executor=executor).segmentation_)
    modes = learned_modes(fit, demos, options.min_mode_rows)
    if options.given_segmentation is not None:
        # nothing was sampled, so nothing is lost: a plain error, before any model is built
        problem = label_problem(labels, modes.num_modes, f"the segmentation {options.given_segmentation} has"
                                + (" (after merging small modes)" if modes.merged else ""))
        if problem:
            raise PctlVarpomdpError(problem)
    problem = label_problem(labels, modes.num_modes)
    model = model_from_fit(fit, modes, demos, labels={} if problem else labels, delta=options.delta,
                           interval=options.interval, name=name, min_mode_rows=options.min_mode_rows,
                           extra_metadata=extra_metadata)
    segmentation = make_segmentation(modes.segmentations, demos.sources, demos.keys, num_modes=modes.num_modes)
    result = Learned(fit=fit, modes=modes, model=model, segmentation=segmentation, seconds=seconds, baseline=base)
    if problem:
        raise LabelError(problem, result)
    return result


def learn_model(series, options: LearnOptions | None = None, **settings) -> tuple[VarPomdp, Segmentation]:
    """``(model, segmentation)`` learned from ``series``; ``options`` and ``settings`` as for :func:`learn`."""
    result = learn(series, options, **settings)
    return result.model, result.segmentation
