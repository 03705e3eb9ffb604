"""`pctl-varpomdp learn` keeps the run when a label is wrong, and `pctl-varpomdp segment` reproduces the
training segmentation of the shipped driving data from the learned model file and segments held-out
series (subprocess runs; one short sampler run shared by the tests)."""

from __future__ import annotations

import importlib.util
import json
import shlex
from pathlib import Path

import numpy as np
import pytest

from pctl_varpomdp.examples import driving
from pctl_varpomdp.learning.metrics import hamming_distance
from pctl_varpomdp.model.io import load_model

DRIVING = Path(__file__).resolve().parents[2] / "specs" / "driving"
DATA = sorted(str(p) for p in DRIVING.glob("demo_*.csv"))
HAVE_MATPLOTLIB = importlib.util.find_spec("matplotlib") is not None


def _modes(path):
    return [np.asarray(s["modes"]) for s in json.loads(Path(path).read_text())["series"]]


@pytest.fixture(scope="module")
def wrong_label_run(run_cli, tmp_path_factory):
    """One sampler run (60 iterations, 1 chain) with a label naming a mode that does not exist."""
    tmp = tmp_path_factory.mktemp("learn")
    (tmp / "model.json").write_text("a good model from an earlier run\n")
    proc = run_cli("learn", *DATA, "--order", "1", "--action-column", "action", "--out", "model.json",
                "--iterations", "60", "--chains", "1", "--min-mode-rows", "20", "--seed", "0", "--quiet",
                "--label", "off_lane=40", *(["--plot", "seg.png"] if HAVE_MATPLOTLIB else []), cwd=tmp)
    return tmp, proc


def test_a_wrong_label_keeps_the_run_and_prints_the_relabel_command(run_cli, wrong_label_run):
    tmp, proc = wrong_label_run
    assert proc.returncode == 2, proc.stderr
    assert "mode 40 does not exist" in proc.stderr and "Traceback" not in proc.stderr
    assert (tmp / "model.json").read_text() == "a good model from an earlier run\n"     # never over --out
    if HAVE_MATPLOTLIB:   # the plot that says which mode is which is written on this path too
        assert (tmp / "seg.png").read_bytes()[:4] == b"\x89PNG" and "(plot: seg.png)" in proc.stderr
    model = load_model(tmp / "model.unlabelled.json")
    assert model.labels == {} and model.num_states >= 2
    seg = tmp / "model.unlabelled.segmentation.json"
    assert json.loads(seg.read_text())["num_modes"] == model.num_states
    line = [l.strip() for l in proc.stderr.splitlines() if l.strip().startswith("pctl-varpomdp label ")]
    assert len(line) == 1
    command = shlex.split(line[0])
    assert command[2] == "model.unlabelled.json" and command[command.index("--out") + 1] == "model.json"
    # the printed command, with the label fixed, labels the learned model: no sampling, no refit
    command[command.index("off_lane=40")] = "off_lane=1"
    fixed = run_cli(*command[1:], cwd=tmp)
    assert fixed.returncode == 0, fixed.stderr
    relabelled = load_model(tmp / "model.json")
    assert relabelled.labels["off_lane"].tolist() == [i == 1 for i in range(model.num_states)]
    assert all(np.array_equal(a.data, b.data) for a, b in zip(relabelled.transitions, model.transitions))
    assert relabelled.metadata["transition_counts"] == model.metadata["transition_counts"]


def test_segment_reproduces_the_training_segmentation(run_cli, wrong_label_run):
    tmp, _ = wrong_label_run
    proc = run_cli("segment", "model.unlabelled.json", *DATA, "--action-column", "action", "--out", "new.json",
                cwd=tmp)
    assert proc.returncode == 0, proc.stderr
    assert "log-likelihood" in proc.stdout and "wrote new.json" in proc.stdout
    train, new = _modes(tmp / "model.unlabelled.segmentation.json"), _modes(tmp / "new.json")
    flat_t, flat_n = np.concatenate(train), np.concatenate(new)
    assert np.array_equal(flat_t < 0, flat_n < 0)
    assert np.mean(flat_t[flat_t >= 0] != flat_n[flat_t >= 0]) <= 0.05       # same mode ids, no matching
    obj = json.loads((tmp / "new.json").read_text())
    assert all(isinstance(s["log_likelihood"], float) for s in obj["series"])
    assert [s["source"] for s in obj["series"]] == DATA
    # the output is a segmentation file learn accepts
    again = run_cli("learn", *DATA, "--order", "1", "--action-column", "action", "--out", "again.json",
                 "--given-segmentation", "new.json", "--quiet", cwd=tmp)
    assert again.returncode == 0, again.stderr


def test_segment_held_out_series_with_and_without_actions(run_cli, wrong_label_run):
    tmp, _ = wrong_label_run
    sc = driving.default_scenario()
    demos = driving.simulate(sc, (300, 250), rng=np.random.default_rng(11))
    held = [str(p) for p in driving.write_demonstrations(demos, tmp / "held", sc, prefix="held")]
    proc = run_cli("segment", "model.unlabelled.json", *held, "--action-column", "action", "--out", "held.json",
                cwd=tmp)
    assert proc.returncode == 0, proc.stderr
    truth = [d.modes[1:] for d in demos]
    assert hamming_distance(truth, [z[1:] for z in _modes(tmp / "held.json")]) <= 0.05
    # the same series without their action column: transitions averaged over actions
    plain = []
    for p in held:
        rows = Path(p).read_text().splitlines()
        out = Path(p).with_name(Path(p).stem + "_plain.csv")
        out.write_text("\n".join(r.rsplit(",", 1)[0] for r in rows) + "\n")
        plain.append(str(out))
    proc = run_cli("segment", "model.unlabelled.json", *plain, "--out", "plain.json", cwd=tmp)
    assert proc.returncode == 0, proc.stderr
    assert "averaged over actions" in proc.stdout
    assert hamming_distance(truth, [z[1:] for z in _modes(tmp / "plain.json")]) <= 0.05


def test_segment_bad_input_is_one_message_with_file_and_line(run_cli, wrong_label_run):
    tmp, _ = wrong_label_run
    rows = Path(DATA[0]).read_text().splitlines()
    bad = tmp / "bad.csv"
    bad.write_text("\n".join(rows[:3] + ["0.1,0.2,oops,0.4,0.5,0.6,none"] + rows[4:]) + "\n")
    proc = run_cli("segment", "model.unlabelled.json", str(bad), "--action-column", "action", "--out", "x.json",
                cwd=tmp)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "bad.csv, line 4: non-numeric cell 'oops'" in proc.stderr
    unknown = tmp / "unknown.csv"
    unknown.write_text("\n".join(rows[:5] + [rows[5].rsplit(",", 1)[0] + ",brake"] + rows[6:]) + "\n")
    proc = run_cli("segment", "model.unlabelled.json", str(unknown), "--action-column", "action", "--out", "x.json",
                cwd=tmp)
    assert proc.returncode == 2 and "unknown.csv, line 6: action 'brake' is not an action of the model" in proc.stderr
    proc = run_cli("segment", str(DRIVING.parent / "paper-example-mdp.json"), DATA[0], "--out", "x.json", cwd=tmp)
    assert proc.returncode == 2 and "fully observable" in proc.stderr
    proc = run_cli("segment", str(DRIVING / "truth.json"), DATA[0], "--out", "x.json", cwd=tmp)
    assert proc.returncode == 2 and "truth.json" in proc.stderr and "Traceback" not in proc.stderr
    proc = run_cli("segment", "model.unlabelled.json", DATA[0], "--action-column", "action", "--out",
                str(tmp / "missing" / "x.json"), cwd=tmp)
    assert proc.returncode == 2 and "does not exist" in proc.stderr
    assert not (tmp / "x.json").exists()
