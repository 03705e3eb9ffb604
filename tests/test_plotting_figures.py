"""pctl_varpomdp.plotting: the PNGs show what they claim (checked on pixels), errors are clear."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")
from matplotlib import colormaps  # noqa: E402
from matplotlib.image import imread  # noqa: E402

from pctl_varpomdp.errors import CheckError, DataError  # noqa: E402
from pctl_varpomdp.logic import ast  # noqa: E402
from pctl_varpomdp.model.io import load_model  # noqa: E402
from pctl_varpomdp.checking.sweep import with_step_bound  # noqa: E402
from pctl_varpomdp.plotting import plot_horizon_sweep, plot_segmentations  # noqa: E402

SPECS = Path(__file__).resolve().parent.parent / "specs"


def colour_fraction(img: np.ndarray, rgb, tol: float = 0.03) -> float:
    return float((np.abs(img[..., :3] - np.asarray(rgb)[None, None, :]) < tol).all(axis=-1).mean())


def band_colour(mode: int):
    # pastel palette at alpha 0.85 over a white axes background
    return 0.85 * np.asarray(colormaps["Set3"].colors[mode]) + 0.15


def test_segmentation_bands_per_method(tmp_path):
    rng = np.random.default_rng(3)
    truth = [np.repeat([0, 1, 2, 3], 50), np.repeat([2, 0, 3, 1], 40)]
    series = [np.cumsum(rng.normal(size=(len(z), 3)), axis=0) for z in truth]
    coarse = [np.minimum(z, 1) for z in truth]  # a 2-mode "HMM" segmentation
    fine = [z.copy() for z in truth]
    fine[0][0] = -1  # no mode on the first row (AR order 1)
    out = tmp_path / "seg.png"
    assert plot_segmentations(out, series, {"HMM": coarse, "AR-HMM": fine}, title="driving") == [str(out)]
    img = imread(out)
    assert img.shape[0] > 200 and img.shape[1] > img.shape[0]  # two methods side by side, wide panels
    left, right = img[:, : img.shape[1] // 2], img[:, img.shape[1] // 2:]
    # left column of panels (HMM): bands (and legend patches) of modes 0 and 1 only; right (AR-HMM): all four
    for mode in (0, 1):
        assert colour_fraction(left, band_colour(mode)) > 0.02
        assert colour_fraction(right, band_colour(mode)) > 0.01
    for mode in (2, 3):
        assert colour_fraction(left, band_colour(mode)) < 0.001
        assert colour_fraction(right, band_colour(mode)) > 0.01


def test_legend_maps_colours_to_mode_ids_with_row_counts_and_names_channels():
    from matplotlib.legend import Legend

    from pctl_varpomdp.plotting import _segmentation_page

    segs = [np.r_[-1, np.repeat([0, 2], [9, 20])], np.repeat([1, 2], [5, 5])]
    series = [np.zeros((30, 2)), np.ones((10, 2))]
    usage = {"AR": np.bincount(np.concatenate([z[z >= 0] for z in segs]))}
    fig = _segmentation_page(series, ["a.csv", "b.csv"], {"AR": segs}, usage, ["lh_x", "lh_y"], "t")
    legends = [a for ax in fig.axes[:2] for a in ax.get_children() if isinstance(a, Legend)]
    texts = [[t.get_text() for t in leg.get_texts()] for leg in legends]
    assert ["m0 (9 rows)", "m1 (5 rows)", "m2 (25 rows)"] in texts
    assert ["lh_x", "lh_y"] in texts
    mode_legend = legends[[i for i, t in enumerate(texts) if t[0] == "m0 (9 rows)"][0]]
    colours = [tuple(h.get_facecolor()[:3]) for h in mode_legend.legend_handles]
    assert colours == [tuple(c) for c in colormaps["Set3"].colors[:3]]
    assert [ax.get_title(loc="left") for ax in fig.axes[2:]] == ["a.csv (AR): 2 modes (m0, m2)",
                                                                  "b.csv (AR): 2 modes (m1, m2)"]


@pytest.mark.parametrize("modes, channels, series, methods", [(3, 2, 2, 1), (10, 3, 8, 1), (12, 12, 1, 1),
                                                                (30, 12, 1, 2), (40, 4, 2, 2), (6, 20, 2, 1)])
def test_legends_titles_and_panels_never_overlap(modes, channels, series, methods):
    """Mode legend, channel legend, page title and panels: pairwise disjoint on the drawn page."""
    from matplotlib.legend import Legend

    from pctl_varpomdp.plotting import _segmentation_page

    rng = np.random.default_rng(0)
    segs = [rng.integers(0, modes, 100) for _ in range(series)]
    data = [rng.normal(size=(100, channels)) for _ in range(series)]
    usage = {f"M{j}": np.bincount(np.concatenate(segs), minlength=modes) for j in range(methods)}
    fig = _segmentation_page(data, [f"s{i}.csv" for i in range(series)], {f"M{j}": segs for j in range(methods)},
                             usage, [f"channel_{c}" for c in range(channels)], "learn --plot")
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    boxes = [c.get_window_extent(r) for ax in fig.axes for c in ax.get_children() if isinstance(c, Legend)]
    boxes += [ax.get_tightbbox(r) for ax in fig.axes if ax.axison] + [fig._suptitle.get_window_extent(r)]
    assert len(boxes) >= 2 + series * methods
    clashes = [(i, j) for i, a in enumerate(boxes) for j, b in enumerate(boxes[i + 1:], i + 1) if a.overlaps(b)]
    assert clashes == []


def test_many_series_go_to_several_pages(tmp_path):
    series = [np.sin(np.arange(30.0))[:, None] * i for i in range(1, 11)]
    segs = [np.arange(30) // 10 for _ in series]
    paths = plot_segmentations(tmp_path / "s.png", series, {"AR-HMM": segs}, series_per_page=4)
    assert paths == [str(tmp_path / n) for n in ("s.png", "s-2.png", "s-3.png")]
    heights = [imread(p).shape[0] for p in paths]
    assert heights[0] == heights[1] > heights[2]          # 4, 4 and 2 series
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s-2.png", "s-3.png", "s.png"]


def test_segmentation_input_errors(tmp_path):
    series = [np.zeros((10, 2)), np.zeros((5, 2))]
    with pytest.raises(DataError, match=r"segmentations\['AR'\]\[1\]: shape \(4,\), expected \(5,\)"):
        plot_segmentations(tmp_path / "x.png", series, {"AR": [np.zeros(10, int), np.zeros(4, int)]})
    with pytest.raises(DataError, match="1 label arrays for 2 series"):
        plot_segmentations(tmp_path / "x.png", series, {"AR": [np.zeros(10, int)]})
    assert not (tmp_path / "x.png").exists()


def test_max_series_limits_the_rows(tmp_path):
    series = [np.sin(np.arange(30.0))[:, None] * i for i in range(1, 7)]
    segs = [np.arange(30) // 10 for _ in series]
    plot_segmentations(tmp_path / "s.png", series, {"AR-HMM": segs}, max_series=2)
    short = imread(tmp_path / "s.png").shape[0]
    plot_segmentations(tmp_path / "t.png", series, {"AR-HMM": segs}, max_series=3)
    assert imread(tmp_path / "t.png").shape[0] > short


def crash_within(k: int) -> ast.ProbBound:
    bound = ast.StepBound(False, ast.Number(k))
    return ast.ProbBound("<=", ast.Number(0.3), ast.Eventually(ast.Label("crash"), bound))


def test_horizon_sweep_on_an_mdp(tmp_path):
    model = load_model(SPECS / "operators" / "mdp.json")
    out = tmp_path / "sweep.png"
    results = plot_horizon_sweep(out, model, crash_within(3), range(0, 7))
    assert [r.horizon for r in results] == list(range(7))
    values = np.array([r.estimate for r in results])
    # fully observable point model: exact values, nondecreasing in k, from 0 to the unbounded 0.4
    np.testing.assert_allclose([r.lower for r in results], values, atol=1e-12)
    np.testing.assert_allclose([r.upper for r in results], values, atol=1e-12)
    assert values[0] == 0 and (np.diff(values) >= -1e-12).all() and values[-1] <= 0.4 + 1e-12
    assert values[1] == pytest.approx(0.1)  # one step: "fast" crashes with 0.1
    verdicts = [r.verdict for r in results]
    assert verdicts[0] == "satisfied" and verdicts[-1] == "violated"
    img = imread(out)
    assert colour_fraction(img, (0xD5 / 255, 0x5E / 255, 0x00 / 255), tol=0.05) > 0.001  # threshold line / markers


def test_horizon_sweep_values_match_the_oracle(tmp_path):
    from tests.oracles.brute_force import bracket, load_raw

    raw = load_raw(SPECS / "operators" / "mdp.json")
    model = load_model(SPECS / "operators" / "mdp.json")
    results = plot_horizon_sweep(tmp_path / "s.png", model, crash_within(1), [1, 2, 4])
    for k, r in zip([1, 2, 4], results):
        lo, hi = bracket(raw, ("F", "crash", k), "max")
        assert r.lower == pytest.approx(lo, abs=1e-9) and r.upper == pytest.approx(hi, abs=1e-9)


def test_horizon_sweep_on_a_pomdp_shows_a_bracket(tmp_path):
    model = load_model(SPECS / "operators" / "pomdp.json")
    query = ast.ProbQuery("max", ast.Eventually(ast.Label("goal"), ast.StepBound(False, ast.Number(1))))
    out = tmp_path / "pomdp.png"
    results = plot_horizon_sweep(out, model, query, [1, 2, 3], check_kwargs={"episodes": 2000, "seed": 1})
    assert all(r.lower <= r.estimate <= r.upper for r in results)
    assert results[-1].upper - results[-1].lower > 0.05  # blind vs MDP: a real bracket to shade
    shade = 0.35 * np.array([0x56, 0xB4, 0xE9]) / 255 + 0.65
    assert colour_fraction(imread(out), shade, tol=0.04) > 0.005


def test_step_bound_rewrite():
    f = ast.ProbQuery("min", ast.Until(ast.Label("a"), ast.Label("b"), None))
    assert with_step_bound(f, 5).path == ast.Until(ast.Label("a"), ast.Label("b"), ast.StepBound(False, ast.Number(5)))
    with pytest.raises(CheckError, match="X, which has no step bound"):
        with_step_bound(ast.ProbQuery("max", ast.Next(ast.Label("a"))), 2)


def test_check_plot_writes_the_sweep(run_cli, tmp_path):
    out = tmp_path / "sweep.png"
    proc = run_cli("check", SPECS / "operators" / "mdp.json", 'P<=0.3 [ F<=4 "crash" ]', "--plot", out, "--quiet")
    assert proc.returncode == 1, proc.stderr  # violated at k = 4
    img = imread(out)
    assert img.shape[0] > 300
    violated = (0xD5 / 255, 0x5E / 255, 0x00 / 255)
    satisfied = (0x00, 0x9E / 255, 0x73 / 255)
    assert colour_fraction(img, violated, tol=0.05) > 0.0005 and colour_fraction(img, satisfied, tol=0.05) > 0.0005
