"""`pctl-varpomdp learn` end to end on a tiny simulated data set (subprocess)."""

from __future__ import annotations

import json

import numpy as np

from pctl_varpomdp.examples import driving
from pctl_varpomdp.model.io import load_model, validate_model


def test_learn_writes_a_valid_interval_model_and_segmentation(run_cli, tmp_path):
    sc = driving.default_scenario()
    demos = driving.simulate(sc, (150, 150), rng=np.random.default_rng(3))
    paths = [str(p) for p in driving.write_demonstrations(demos, tmp_path, sc)]
    out, seg = tmp_path / "m.json", tmp_path / "seg.json"
    cmd = ["learn", *paths, "--order", "1", "--out", str(out),
           "--segmentation", str(seg), "--iterations", "15", "--chains", "1", "--seed", "1",
           "--action-column", "action", "--label", "first=m0", "--delta", "0.05"]
    proc = run_cli(*cmd)
    assert proc.returncode == 0, proc.stderr
    assert "learned" in proc.stdout and "modes" in proc.stdout and "wrote" in proc.stdout
    model = load_model(out)
    validate_model(model)
    k = model.num_states
    assert model.states == tuple(f"m{i}" for i in range(k))
    assert model.actions == ("no_right_turn", "none", "steering_torque")
    assert model.is_interval and model.delta == 0.05
    assert model.labels["first"].tolist() == [True] + [False] * (k - 1)
    assert model.metadata["learned_from"] == paths
    obj = json.loads(seg.read_text())
    assert obj["num_modes"] == k
    assert [s["source"] for s in obj["series"]] == paths
    for entry in obj["series"]:
        modes = np.asarray(entry["modes"])
        assert modes.shape == (150,) and modes[0] == -1 and np.all(modes[1:] >= 0) and modes.max() < k
    # the transition counts recorded in the model are the segmentation's
    z = [np.asarray(s["modes"]) for s in obj["series"]]
    total = sum(np.sum((a[:-1] >= 0) & (a[1:] >= 0)) for a in z)
    counted = sum(np.sum(c) for c in model.metadata["transition_counts"].values())
    assert counted == total == 2 * 148


def test_learn_plot_writes_png(run_cli, tmp_path):
    import pytest

    pytest.importorskip("matplotlib")
    sc = driving.default_scenario()
    demos = driving.simulate(sc, (80,), rng=np.random.default_rng(4))
    paths = [str(p) for p in driving.write_demonstrations(demos, tmp_path, sc)]
    png = tmp_path / "seg.png"
    cmd = ["learn", *paths, "--order", "1", "--out",
           str(tmp_path / "m.json"), "--iterations", "5", "--chains", "1", "--plot", str(png), "--quiet"]
    proc = run_cli(*cmd)
    # without --action-column the action names are bad observations, and the message says what to do
    assert proc.returncode == 2 and "pass --action-column action" in proc.stderr
    proc = run_cli(*cmd + ["--action-column", "action"])
    assert proc.returncode == 0, proc.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
