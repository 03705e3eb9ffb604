"""PNG plots (optional extra ``plot``: ``pip install 'pctl_varpomdp[plot]'``).

* :func:`plot_segmentations`: each series' channels as lines over coloured
  bands of its segmentation, one row of panels per method, so an HMM and an
  AR-HMM segmentation of the same data line up (the paper's Figures 3 and 4);
* :func:`plot_horizon_sweep`: a property re-checked with its step bound set to
  each k, the certified bracket (shaded) and the estimate against k.

Figures are drawn with matplotlib's Agg canvas directly (no pyplot state, no
display needed).
"""

from __future__ import annotations

import dataclasses
import os
from typing import Mapping, Sequence

import numpy as np

from pctl_varpomdp.errors import CheckError, DataError, OptionalDependencyError, PctlVarpomdpError

__all__ = ["plot_segmentations", "plot_horizon_sweep", "with_step_bound"]

_INSTALL = "install the extra with: pip install 'pctl_varpomdp[plot]'"

try:  # fail at import, so a CLI can refuse --plot before a long check
    import matplotlib  # noqa: F401
except ImportError as _err:
    raise OptionalDependencyError(f"plotting needs matplotlib, which is not installed; {_INSTALL}") from _err

_VERDICT_COLOURS = {"satisfied": "#009E73", "violated": "#D55E00", "unknown": "#7f7f7f"}


def _figure(width: float, height: float):
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as err:
        raise OptionalDependencyError(f"plotting needs matplotlib, which is not installed; {_INSTALL}") from err
    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path) -> None:
    from pctl_varpomdp._atomic import atomic_open

    try:
        with atomic_open(path, "wb") as fh:   # a failed or interrupted draw never truncates an old plot
            fig.savefig(fh, format="png")
    except OSError as err:
        raise PctlVarpomdpError(f"cannot write plot {os.fspath(path)!r}: {err.strerror or err}") from None


def _mode_colours(count: int):
    from matplotlib import colormaps

    # pastel, well-separated hues behind the channel lines (which use matplotlib's strong default cycle)
    base = colormaps["Set3"].colors + colormaps["Pastel1"].colors + colormaps["Pastel2"].colors
    return [base[i % len(base)] for i in range(max(count, 1))]


def plot_segmentations(path, series: Sequence[np.ndarray], segmentations: Mapping[str, Sequence[np.ndarray]],
                       *, title: str = "", max_series: int | None = 4, channel_names: Sequence[str] | None = None) -> None:
    """Write a PNG comparing segmentations of the same series.

    ``series``: list of (T_i, n) arrays (a 1-D array is one channel);
    ``segmentations``: method name -> list of int arrays (T_i,), one per series
    (-1 = no mode, e.g. the first r rows of an AR fit; drawn blank).  Grid:
    one row per method, one column per series (the first ``max_series``).
    Mode colours are per method: mode ids of different methods are not matched.
    """
    arrays = [np.asarray(s, dtype=float) for s in series]
    arrays = [a[:, None] if a.ndim == 1 else a for a in arrays]
    if not arrays or any(a.ndim != 2 or a.shape[0] == 0 for a in arrays):
        raise DataError("series: expected a non-empty list of (T, n) arrays with T >= 1")
    if not segmentations:
        raise DataError("segmentations: expected at least one method name -> list of label arrays")
    labels = {}
    for method, segs in segmentations.items():
        segs = [np.asarray(z) for z in segs]
        if len(segs) != len(arrays):
            raise DataError(f"segmentations[{method!r}]: {len(segs)} label arrays for {len(arrays)} series")
        for i, (z, a) in enumerate(zip(segs, arrays)):
            if z.shape != (a.shape[0],):
                raise DataError(f"segmentations[{method!r}][{i}]: shape {z.shape}, expected ({a.shape[0]},) "
                                f"to match series {i}")
        labels[method] = segs
    shown = len(arrays) if max_series is None else min(len(arrays), max_series)
    methods = list(labels)

    fig = _figure(max(6.0, 4.8 * shown), 2.4 * len(methods) + 0.8)
    axes = fig.subplots(len(methods), shown, squeeze=False, sharex="col")
    from matplotlib.colors import ListedColormap

    for row, method in enumerate(methods):
        segs = labels[method]
        k = int(max((z.max() for z in segs), default=-1)) + 1
        cmap = ListedColormap(_mode_colours(k)).with_extremes(bad=(1, 1, 1, 0))
        for col in range(shown):
            ax, data, z = axes[row, col], arrays[col], segs[col]
            t = np.arange(data.shape[0])
            lo, hi = float(data.min()), float(data.max())
            pad = 0.05 * (hi - lo) if hi > lo else 1.0
            lo, hi = lo - pad, hi + pad
            # the whole label sequence as one image row: bands without a loop over segments
            band = np.ma.masked_less(z[None, :].astype(float), 0)
            ax.imshow(band, aspect="auto", cmap=cmap, vmin=-0.5, vmax=max(k, 1) - 0.5, alpha=0.85,
                      extent=(-0.5, data.shape[0] - 0.5, lo, hi), interpolation="nearest", zorder=0)
            for c in range(data.shape[1]):
                name = channel_names[c] if channel_names is not None and c < len(channel_names) else f"ch {c}"
                ax.plot(t, data[:, c], lw=0.9, zorder=2, label=name)
            ax.set_ylim(lo, hi)
            ax.set_xlim(-0.5, data.shape[0] - 0.5)
            used = np.unique(z[z >= 0]).size
            ax.set_title(f"{method}: series {col}, {used} mode{'s' if used != 1 else ''}", fontsize=9)
            if row == len(methods) - 1:
                ax.set_xlabel("time step")
            if col == 0:
                ax.set_ylabel(method)
        if row == 0 and arrays[0].shape[1] <= 12:
            axes[0, 0].legend(fontsize=7, loc="upper right", ncol=min(arrays[0].shape[1], 4), framealpha=0.7)
    heading = title or "segmentations"
    if shown < len(arrays):
        heading += f" (first {shown} of {len(arrays)} series)"
    fig.suptitle(heading)
    fig.tight_layout()
    _save(fig, path)


def with_step_bound(formula, k: int):
    """The top-level P formula with its path formula's step bound replaced by ``<=k``.

    Works on unbounded operators too (they become bounded); ``X`` has no step
    bound and raises CheckError.
    """
    from pctl_varpomdp.logic import ast

    if not isinstance(formula, (ast.ProbBound, ast.ProbQuery)):
        raise CheckError(f"horizon sweep: {formula} is not a P[...] property")
    if isinstance(formula.path, ast.Next):
        raise CheckError(f"horizon sweep: {formula} uses X, which has no step bound to vary; "
                         "use U<=k, F<=k, G<=k, W<=k or R<=k")
    bound = ast.StepBound(False, ast.Number(int(k)))
    return dataclasses.replace(formula, path=dataclasses.replace(formula.path, bound=bound))


def _threshold(formula, constants) -> float | None:
    from pctl_varpomdp.logic import ast

    if not isinstance(formula, ast.ProbBound):
        return None
    if isinstance(formula.threshold, ast.Number):
        return float(formula.threshold.value)
    from pctl_varpomdp.logic import resolve

    return float(resolve(formula, dict(constants or {})).threshold.value)


def plot_horizon_sweep(path, model, formula, horizons: Sequence[int], *, options=None,
                       check_kwargs: Mapping | None = None):
    """Re-check ``formula`` with step bound k for every k in ``horizons``; write a PNG; return the results.

    ``formula``: text or AST of a top-level ``P`` bound or query.  ``options`` a
    ``CheckOptions``, ``check_kwargs`` flat settings over it (and ``constants``);
    every horizon draws its own ``SeedSequence(seed).spawn`` child.  The plot
    shows the certified bracket [lower, upper] (shaded), the estimate, the
    verdict of each k (marker colour) and, for a bound, the threshold line.
    """
    from pctl_varpomdp.checking import check
    from pctl_varpomdp.checking.checker import property_streams, resolve_options
    from pctl_varpomdp.logic import ast, parse

    ks = [int(k) for k in horizons]
    if not ks or any(k < 0 for k in ks) or any(k != h for k, h in zip(ks, horizons)):
        raise CheckError(f"horizons={list(horizons)!r}: expected a non-empty list of integers >= 0")
    ks = sorted(set(ks))
    kwargs = dict(check_kwargs or {})
    constants = kwargs.pop("constants", None)
    opts = resolve_options(options, kwargs)
    base = parse(formula) if isinstance(formula, str) else formula
    results = [check(model, with_step_bound(base, k), options=opts, constants=constants, stream=s)
               for k, s in zip(ks, property_streams(opts.seed, len(ks)))]
    failed = [r for r in results if r.error]
    if failed:
        raise CheckError(f"horizon sweep: {failed[0].formula}: {failed[0].error}")
    lower = np.array([r.lower for r in results], dtype=float)
    upper = np.array([r.upper for r in results], dtype=float)
    estimate = np.array([r.estimate for r in results], dtype=float)
    quantity = results[0].quantity

    fig = _figure(7.0, 4.2)
    ax = fig.subplots()
    exact = bool(np.all(lower == upper))
    bracket_label = "certified bracket [lower, upper]" + (" (exact: lower = upper)" if exact else "")
    ax.fill_between(ks, lower, upper, color="#56B4E9", alpha=0.35, label=bracket_label)
    ax.plot(ks, lower, color="#0072B2", lw=0.8)
    ax.plot(ks, upper, color="#0072B2", lw=0.8)
    ax.plot(ks, estimate, color="black", lw=1.2, label="estimate (best policy found)")
    threshold = _threshold(base, constants)
    if threshold is not None:
        ax.axhline(threshold, color="#444444", ls="--", lw=1.2, label=f"threshold: P{base.comparison}{threshold:g}")
        for verdict, colour in _VERDICT_COLOURS.items():
            sel = [i for i, r in enumerate(results) if r.verdict == verdict]
            if sel:
                ax.scatter(np.array(ks)[sel], estimate[sel], color=colour, zorder=3, s=28, label=verdict)
    else:
        ax.scatter(ks, estimate, color="black", zorder=3, s=18)
    name = {"max": "max over policies", "min": "min over policies"}.get(quantity, "probability")
    ax.set_xlabel("step bound k")
    ax.set_ylabel(f"probability ({name})")
    ax.set_ylim(-0.02, 1.02)
    symbolic = dataclasses.replace(base, path=dataclasses.replace(base.path, bound=ast.StepBound(False, ast.ConstRef("k"))))
    ax.set_title(f"{symbolic}   (k = {ks[0]}..{ks[-1]})", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    _save(fig, path)
    return results
