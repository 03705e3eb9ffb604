"""Driving simulator: determinism, ground truth consistency, shipped data = regeneration."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pctl_varpomdp.examples import driving
from pctl_varpomdp.learning.data import load_demonstrations

SHIPPED = Path(__file__).resolve().parents[2] / "specs" / "driving"


def test_simulation_is_deterministic_for_a_seed():
    sc = driving.default_scenario()
    a = driving.simulate(sc, (120, 90), rng=np.random.default_rng(5))
    b = driving.simulate(sc, (120, 90), rng=np.random.default_rng(5))
    c = driving.simulate(sc, (120, 90), rng=np.random.default_rng(6))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.observations, y.observations)
        np.testing.assert_array_equal(x.modes, y.modes)
        np.testing.assert_array_equal(x.actions, y.actions)
    assert not np.array_equal(a[0].observations, c[0].observations)


def test_scenario_is_a_valid_ar_hmm():
    sc = driving.default_scenario()
    np.testing.assert_allclose(sc.transitions.sum(axis=2), 1.0)
    assert np.all(np.abs(np.linalg.eigvals(sc.lags)) < 1)  # every mode is stable
    np.testing.assert_allclose(sc.means[0], driving._pose(0.0))
    # distinct resting poses: the closest pair of modes is far apart relative to the noise
    gaps = np.linalg.norm(sc.means[:, None] - sc.means[None], axis=2) + np.eye(4) * 9
    assert gaps.min() > 5 * np.sqrt(sc.covs[:, 0, 0].max())


def test_modes_follow_actions_of_the_previous_row():
    """Empirical transitions per action match the scenario's (the credit convention)."""
    sc = driving.default_scenario()
    demos = driving.simulate(sc, (20000,), rng=np.random.default_rng(0))
    z, a = demos[0].modes, demos[0].actions
    counts = np.zeros_like(sc.transitions)
    np.add.at(counts, (a[:-1], z[:-1], z[1:]), 1)
    freq = counts / counts.sum(axis=2, keepdims=True)
    np.testing.assert_allclose(freq[:, 0], sc.transitions[:, 0], atol=0.01)


def test_shipped_data_equals_regeneration(tmp_path):
    driving.generate_dataset(tmp_path)
    shipped = sorted(p.name for p in SHIPPED.iterdir() if p.suffix in (".csv", ".json", ".pctl"))
    made = sorted(p.name for p in tmp_path.iterdir())
    assert shipped == made
    for name in made:
        if name.endswith(".csv"):
            a = load_demonstrations([str(SHIPPED / name)], order=1, action_column="action")
            b = load_demonstrations([str(tmp_path / name)], order=1, action_column="action")
            np.testing.assert_allclose(a.series[0], b.series[0], atol=2e-6)
            assert a.action_names == b.action_names
            np.testing.assert_array_equal(a.actions[0], b.actions[0])
        elif name.endswith(".json"):
            assert json.loads((SHIPPED / name).read_text()) == json.loads((tmp_path / name).read_text())
        else:
            assert (SHIPPED / name).read_text() == (tmp_path / name).read_text()


def test_written_csv_and_truth_agree(tmp_path):
    sc = driving.default_scenario()
    demos = driving.simulate(sc, (50, 60), rng=np.random.default_rng(1))
    paths = driving.write_demonstrations(demos, tmp_path, sc, seed=1)
    loaded = load_demonstrations([str(p) for p in paths], order=1, action_column="action")
    assert loaded.channels == driving.CHANNELS
    truth = driving.load_truth(tmp_path)
    for demo, series, acts, entry in zip(demos, loaded.series, loaded.actions, truth["series"]):
        np.testing.assert_allclose(series, demo.observations, atol=1e-6)
        names = np.asarray(loaded.action_names)[acts]
        assert names.tolist() == np.asarray(sc.actions)[demo.actions].tolist()
        np.testing.assert_array_equal(entry["modes"], demo.modes)
    assert truth["labels"]["off_lane"] == ["off_lane"]
