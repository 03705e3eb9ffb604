"""PNG plots (optional extra ``plot``: ``pip install 'pctl_varpomdp[plot]'``).

* :func:`plot_segmentations`: each series' channels as lines over coloured
  bands of its segmentation, one row of panels per series and one column per
  method, so an HMM and an AR-HMM segmentation of the same data line up (the
  paper's Figures 3 and 4), with a legend mapping colours to mode ids and
  several pages for many series;
* :func:`plot_sweep` (:func:`plot_horizon_sweep` checks and plots): a property re-checked with its step bound set to
  each k, the certified bracket (shaded) and the estimate against k.

Figures are drawn with matplotlib's Agg canvas directly (no pyplot state, no
display needed).
"""

from __future__ import annotations

import dataclasses
import os
from typing import Mapping, Sequence

import numpy as np

from pctl_varpomdp.errors import DataError, OptionalDependencyError, PctlVarpomdpError
from pctl_varpomdp._atomic import atomic_open
from pctl_varpomdp.checking.sweep import HorizonSweep, horizon_sweep
from pctl_varpomdp.logic import ast

__all__ = ["plot_segmentations", "plot_horizon_sweep", "plot_sweep", "page_paths"]

_INSTALL = "install the extra with: pip install 'pctl_varpomdp[plot]'"

try:  # fail at import, so a CLI can refuse --plot before a long check
    import matplotlib  # noqa: F401
except ImportError as _err:
    raise OptionalDependencyError(f"plotting needs matplotlib, which is not installed; {_INSTALL}") from _err

_VERDICT_COLOURS = {"satisfied": "#009E73", "violated": "#D55E00", "unknown": "#7f7f7f"}


def _figure(width: float, height: float):
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg  # optional extra 'plot'
        from matplotlib.figure import Figure  # optional extra 'plot'
    except ImportError as err:
        raise OptionalDependencyError(f"plotting needs matplotlib, which is not installed; {_INSTALL}") from err
    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path) -> None:
    try:
        with atomic_open(path, "wb") as fh:   # a failed or interrupted draw never truncates an old plot
            fig.savefig(fh, format="png")
    except OSError as err:
        raise PctlVarpomdpError(f"cannot write plot {os.fspath(path)!r}: {err.strerror or err}") from None


def _mode_colours(count: int):
    from matplotlib import colormaps  # optional extra 'plot'

    # pastel, well-separated hues behind the channel lines (which use matplotlib's strong default cycle);
    # beyond the 29 pastel colours, evenly spaced light hues so that no two modes share a colour
    base = colormaps["Set3"].colors + colormaps["Pastel1"].colors + colormaps["Pastel2"].colors
    if count <= len(base):
        return list(base[:max(count, 1)])
    hues = colormaps["hsv"](np.linspace(0.0, 1.0, count, endpoint=False))[:, :3]
    return [tuple(0.45 * h + 0.55) for h in hues]


_BAND_ALPHA = 0.85


def page_paths(path, pages: int) -> list[str]:
    """``FILE.png`` for the first page, ``FILE-2.png``, ``FILE-3.png``, ... for the next ones."""
    root, ext = os.path.splitext(os.fspath(path))
    return [os.fspath(path)] + [f"{root}-{p}{ext or '.png'}" for p in range(2, pages + 1)]


def plot_segmentations(path, series: Sequence[np.ndarray], segmentations: Mapping[str, Sequence[np.ndarray]],
                       *, title: str = "", max_series: int | None = None, channel_names: Sequence[str] | None = None,
                       series_names: Sequence[str] | None = None, series_per_page: int = 8,
                       mode_names: Mapping[str, Sequence[str]] | None = None) -> list[str]:
    """Write PNGs showing every series' channels over coloured bands of its segmentation(s).

    ``series``: list of (T_i, n) arrays (a 1-D array is one channel);
    ``segmentations``: method name -> list of int arrays (T_i,), one per series
    (-1 = no mode, e.g. the first r rows of an AR fit; drawn blank).  One row of
    panels per series, one column per method, so segmentations of the same series
    line up side by side; above each column a legend maps every colour to its mode
    id ``m0, m1, ...`` with the number of rows it labels (colours are per method:
    mode ids of different methods are not matched); channels are named by
    ``channel_names`` (e.g. the CSV header).  ``series_per_page`` series per PNG:
    more series go to ``FILE-2.png``, ``FILE-3.png``, ... (:func:`page_paths`).
    ``max_series`` (None: all) limits how many are drawn.  ``mode_names``: method -> a name per mode
    id for the legend and titles (e.g. a model's state names with their labels; default ``m0, m1, ...``).
    Returns the paths written.
    """
    arrays = [np.asarray(s, dtype=float) for s in series]
    arrays = [a[:, None] if a.ndim == 1 else a for a in arrays]
    if not arrays or any(a.ndim != 2 or a.shape[0] == 0 for a in arrays):
        raise DataError("series: expected a non-empty list of (T, n) arrays with T >= 1")
    if not segmentations:
        raise DataError("segmentations: expected at least one method name -> list of label arrays")
    if series_per_page < 1:
        raise DataError(f"series_per_page: expected >= 1, got {series_per_page}")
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
    names = list(series_names) if series_names is not None else [f"series {i}" for i in range(len(arrays))]
    shown = len(arrays) if max_series is None else min(len(arrays), max_series)
    methods = list(labels)
    # per method: number of modes and rows per mode over ALL series (the legend is the same on every page)
    usage = {m: np.bincount(np.concatenate([z[z >= 0] for z in labels[m]]).astype(int),
                            minlength=int(max((z.max() for z in labels[m]), default=-1)) + 1)
             for m in methods}
    pages = [list(range(p, min(p + series_per_page, shown))) for p in range(0, shown, series_per_page)]
    paths = page_paths(path, len(pages))
    for page, (rows, out) in enumerate(zip(pages, paths), start=1):
        heading = title or "segmentations"
        if len(pages) > 1:
            heading += f" (page {page} of {len(pages)}: series {rows[0] + 1}-{rows[-1] + 1} of {shown})"
        elif shown < len(arrays):
            heading += f" (first {shown} of {len(arrays)} series)"
        fig = _segmentation_page([arrays[i] for i in rows], [names[i] for i in rows],
                                 {m: [labels[m][i] for i in rows] for m in methods}, usage, channel_names, heading,
                                 dict(mode_names or {}))
        _save(fig, out)
    return paths


def _segmentation_page(arrays, names, labels, usage, channel_names, heading, mode_names=None):
    from matplotlib.colors import ListedColormap  # optional extra 'plot'
    from matplotlib.lines import Line2D  # optional extra 'plot'
    from matplotlib.patches import Patch  # optional extra 'plot'

    methods = list(labels)
    mode_names = mode_names or {}
    n_rows, n_cols = len(arrays), len(methods)
    called_by = {m: list(mode_names.get(m, ()))[:usage[m].size] + [f"m{i}" for i in range(len(mode_names.get(m, ())),
                                                                                        usage[m].size)]
                 for m in methods}
    # legend columns: as many as fit the panel width at the longest entry (at most 6)
    ncols = {m: max(1, min(6, usage[m].size, int((100 if n_cols == 1 else 70) //
                                                  (max((len(c) for c in called_by[m]), default=2) + 12))))
             for m in methods}
    key_rows = max(-(-usage[m].size // ncols[m]) for m in methods)
    show_channels = arrays[0].shape[1] <= 12
    # the modes' legend and the channels' legend get rows of their own (heights in inches from their
    # entries), so that neither can run into the other however many modes and channels there are
    legend_height = 0.35 + 0.22 * key_rows
    channel_height = 0.3 + 0.2 * -(-arrays[0].shape[1] // 6) if show_channels else 0.0
    heads = [legend_height] + ([channel_height] if show_channels else [])
    first = len(heads)
    fig = _figure(max(7.0, (11.0 if n_cols == 1 else 7.5) * n_cols), sum(heads) + 1.9 * n_rows + 0.6)
    grid = fig.add_gridspec(n_rows + first, n_cols, height_ratios=heads + [1.9] * n_rows)
    for col, method in enumerate(methods):
        counts = usage[method]
        k = counts.size
        called = called_by[method]
        colours = _mode_colours(k)
        cmap = ListedColormap(colours).with_extremes(bad=(1, 1, 1, 0))
        key = fig.add_subplot(grid[0, col])
        key.axis("off")
        handles = [Patch(facecolor=colours[i], alpha=_BAND_ALPHA, edgecolor="0.4", lw=0.5,
                         label=f"{called[i]} ({int(counts[i])} rows)") for i in range(k)]
        key.legend(handles=handles, loc="upper left", ncol=ncols[method], fontsize=7,
                   title=f"{method}: {k} mode{'s' if k != 1 else ''}", title_fontsize=8, frameon=False,
                   borderaxespad=0.0)
        if col == 0 and show_channels:   # in the row under the modes' legend
            chan = fig.add_subplot(grid[1, col])
            chan.axis("off")
            lines = [Line2D([], [], color=f"C{c}", lw=1.2,
                            label=channel_names[c] if channel_names is not None and c < len(channel_names)
                            else f"ch {c}") for c in range(arrays[0].shape[1])]
            chan.legend(handles=lines, loc="upper left", ncol=min(len(lines), 6), fontsize=7, title="channels",
                        title_fontsize=8, frameon=False, borderaxespad=0.0)
        for row, (data, name) in enumerate(zip(arrays, names)):
            ax = fig.add_subplot(grid[row + first, col])
            z = labels[method][row]
            t = np.arange(data.shape[0])
            lo, hi = float(data.min()), float(data.max())
            pad = 0.05 * (hi - lo) if hi > lo else 1.0
            lo, hi = lo - pad, hi + pad
            # the whole label sequence as one image row: bands without a loop over segments
            band = np.ma.masked_less(z[None, :].astype(float), 0)
            ax.imshow(band, aspect="auto", cmap=cmap, vmin=-0.5, vmax=max(k, 1) - 0.5, alpha=_BAND_ALPHA,
                      extent=(-0.5, data.shape[0] - 0.5, lo, hi), interpolation="nearest", zorder=0)
            for c in range(data.shape[1]):
                ax.plot(t, data[:, c], lw=0.9, zorder=2, color=f"C{c % 10}")
            ax.set_ylim(lo, hi)
            ax.set_xlim(-0.5, data.shape[0] - 0.5)
            used = np.unique(z[z >= 0])
            listed = ", ".join(called[i] for i in used[:12]) + (", ..." if used.size > 12 else "")
            if len(listed) > (90 if n_cols == 1 else 45):   # long names: the legend has them
                listed = listed[:(87 if n_cols == 1 else 42)].rstrip(", ") + "..."
            ax.set_title(f"{name} ({method}): {used.size} mode{'s' if used.size != 1 else ''} ({listed})",
                         fontsize=8, loc="left")
            ax.tick_params(labelsize=7)
            if row == n_rows - 1:
                ax.set_xlabel("time step (row)", fontsize=8)
    fig.suptitle(heading, fontsize=10)
    # tight_layout ignores the suptitle: keep a band of about 0.35 in at the top for it, so that the
    # legends below never run into it (a tall page of many series left it a smaller fraction)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.35 / fig.get_figheight()))
    return fig


def plot_horizon_sweep(path, model, formula, horizons: Sequence[int], *, options=None,
                       check_kwargs: Mapping | None = None):
    """Re-check ``formula`` with step bound k for every k in ``horizons``
    (:func:`pctl_varpomdp.checking.sweep.horizon_sweep`), write the PNG (:func:`plot_sweep`) and
    return the results; ``check_kwargs`` are flat settings over ``options`` (and ``constants``)."""
    kwargs = dict(check_kwargs or {})
    sweep = horizon_sweep(model, formula, horizons, options=options, **kwargs)
    plot_sweep(path, sweep)
    return list(sweep.results)


def plot_sweep(path, sweep: HorizonSweep) -> None:
    """The certified bracket [lower, upper] of every k (shaded), the estimate, the verdict of each k
    (marker colour) and, for a bound, the threshold line; written to ``path`` as PNG."""
    ks, results, base, threshold = list(sweep.horizons), sweep.results, sweep.formula, sweep.threshold
    lower, upper, estimate = sweep.lower, sweep.upper, sweep.estimate
    quantity = results[0].quantity
    fig = _figure(7.0, 4.2)
    ax = fig.subplots()
    exact = bool(np.all(lower == upper))
    bracket_label = "certified bracket [lower, upper]" + (" (exact: lower = upper)" if exact else "")
    ax.fill_between(ks, lower, upper, color="#56B4E9", alpha=0.35, label=bracket_label)
    ax.plot(ks, lower, color="#0072B2", lw=0.8)
    ax.plot(ks, upper, color="#0072B2", lw=0.8)
    ax.plot(ks, estimate, color="black", lw=1.2, label="estimate (best policy found)")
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
