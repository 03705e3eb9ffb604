"""`synthesize`, `run` and `check --controller` in subprocesses: the loop on the paper's example and a
shipped driving demonstration, and bad input exiting 2 with one message."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "specs" / "paper-example.json"
MAZE = ROOT / "tests" / "model" / "storm" / "maze_2.drn"


@pytest.fixture(scope="module")
def paper_controller(run_cli, tmp_path_factory):
    d = tmp_path_factory.mktemp("ctl")
    out = run_cli("synthesize", PAPER, 'Pmax=? [ true U<=4 "Fail" ]', "--out", d / "c.json", "--episodes", 3000, cwd=d)
    assert out.returncode == 0, out.stderr
    return d / "c.json", out.stdout


def test_synthesize_prints_the_checkers_bracket_and_the_certificate(paper_controller):
    path, stdout = paper_controller
    doc = json.loads(path.read_text())
    cert = doc["certificate"]
    assert doc["format"] == "pctl-varpomdp-controller" and doc["version"] == 2
    assert cert["checker"]["lower"] <= cert["bound"] + 1e-12 and cert["lower"] <= cert["upper"]
    assert "certificate:" in stdout and "checker:" in stdout


def test_check_with_the_controller_reports_its_value(run_cli, paper_controller, tmp_path):
    path, _ = paper_controller
    out = run_cli("check", PAPER, 'P=? [ true U<=4 "Fail" ]; P>=0.5 [ F<=4 "Fail" ]', "--controller", path, "--json",
                  "--episodes", 2000, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    props = json.loads(out.stdout)["properties"]
    assert [p["quantity"] for p in props] == ["controller", "controller"]
    assert all("controller" in p["method"] for p in props)
    assert props[1]["verdict"] == "satisfied" and props[0]["lower"] > 0.5
    assert all(p["seconds"] >= 0.0 for p in props)          # the table's seconds column, as check has it


def test_run_replays_a_recording_to_csv_and_json(run_cli, paper_controller, tmp_path):
    path, _ = paper_controller
    data = tmp_path / "obs.csv"
    doc = json.loads(path.read_text())
    n = len(doc["filter"]["offsets"][0])
    data.write_text(",".join(f"c{i}" for i in range(n)) + "\n" + "\n".join(",".join(["0.1"] * n) for _ in range(8)))
    out = run_cli("run", path, data, "--out", tmp_path / "steps.csv", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    rows = list(csv.DictReader((tmp_path / "steps.csv").open()))
    assert len(rows) == doc["horizon"] + 1 and rows[0]["action"] in doc["actions"]
    assert abs(sum(float(rows[0][s]) for s in doc["states"]) - 1) < 1e-9
    out = run_cli("run", path, data, "--out", tmp_path / "steps.json", cwd=tmp_path)
    assert out.returncode == 0 and len(json.loads((tmp_path / "steps.json").read_text())["steps"]) == doc["horizon"]


def test_run_replays_a_shipped_driving_demonstration(run_cli, tmp_path):
    """A controller of the simulator's true driving model, replayed on specs/driving/demo_01.csv."""
    import numpy as np
    import scipy.sparse as sp

    from pctl_varpomdp.examples import driving
    from pctl_varpomdp.model.io import save_model
    from pctl_varpomdp.model.varpomdp import ObservationModel, VarPomdp

    sc = driving.default_scenario()
    states = sc.modes
    model = VarPomdp(states=states, actions=sc.actions, transitions=tuple(sp.csr_array(t) for t in sc.transitions),
                     labels={k: np.isin(states, v) for k, v in sc.labels.items()}, initial_belief=sc.start,
                     observations=ObservationModel(sc.lags[:, None], sc.offsets, sc.covs), name="driving-truth")
    truth = tmp_path / "truth.json"
    save_model(model, truth)
    out = run_cli("synthesize", truth, 'Pmin=? [ F<=10 "off_lane" ]', "--out", tmp_path / "d.json", "--episodes", 500,
                  cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    out = run_cli("run", tmp_path / "d.json", ROOT / "specs" / "driving" / "demo_01.csv", "--action-column", "action",
                  "--out", tmp_path / "s.json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    steps = json.loads((tmp_path / "s.json").read_text())["steps"]
    assert len(steps) == 10


def test_discrete_controller_replays_observation_names(run_cli, tmp_path):
    """A run of the maze under the controller's own actions, recorded as observation names, replays exactly."""
    import numpy as np

    from pctl_varpomdp.controller import Controller
    from pctl_varpomdp.model.io import load_model

    out = run_cli("synthesize", MAZE, 'Pmax=? [ !"bad" U<=5 "goal" ]', "--out", tmp_path / "m.json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    model, c = load_model(MAZE), Controller.load(tmp_path / "m.json")
    assert c.spec.certificate.exact
    rng = np.random.default_rng(2)
    T, O, names = model.transition_tensor, model.observations.matrix, model.observations.names
    s = rng.choice(model.num_states, p=model.initial_belief)
    seen = [names[rng.choice(O.shape[1], p=O[s])]]
    c.reset(observation=seen[0])
    actions = []
    while c.steps_left and not c.decided:     # once decided, the world may leave the filter's model
        actions.append(c.act())
        row = T[model.actions.index(actions[-1]), s]
        s = rng.choice(model.num_states, p=row / row.sum())      # the file's rows are rounded
        seen.append(names[rng.choice(O.shape[1], p=O[s])])
        c.observe(seen[-1])
    (tmp_path / "z.csv").write_text("observation\n" + "\n".join(seen) + "\n")
    out = run_cli("run", tmp_path / "m.json", tmp_path / "z.csv", "--out", tmp_path / "z_steps.csv", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    rows = list(csv.DictReader((tmp_path / "z_steps.csv").open()))
    assert [r["action"] for r in rows[:-1]] == actions and len(actions) >= 1
    np.testing.assert_allclose([float(rows[-1][st]) for st in model.states], c.belief, atol=1e-11)


@pytest.mark.parametrize("args, message", [
    (("run", "{bad}", "{data}", "--out", "{tmp}/o.csv"), "not valid JSON"),
    (("run", "{ctl}", "{data}", "--out", "{tmp}/o.txt"), ".csv or a .json"),
    (("run", "{ctl}", "{wide}", "--out", "{tmp}/o.csv"), "observation columns"),
    (("check", str(PAPER), 'P=? [ F<=3 "Fail" ]', "--controller", "{bad}"), "not valid JSON"),
    (("check", str(MAZE), 'P=? [ F<=3 "goal" ]', "--controller", "{ctl}"), "controller is for a var model"),
    (("synthesize", str(PAPER), 'P=? [ F<=3 "Fail" ]', "--out", "{tmp}/x.json"), "which optimum"),
    (("synthesize", str(PAPER), 'Pmax=? [ X "Fail" ]', "--out", "{tmp}/x.json"), "X is decided"),
])
def test_bad_input_exits_2_with_one_message(run_cli, paper_controller, tmp_path, args, message):
    path, _ = paper_controller
    (tmp_path / "bad.json").write_text("{ nope")
    (tmp_path / "data.csv").write_text("a,b,c\n" + "0,0,0\n" * 6)
    (tmp_path / "wide.csv").write_text("a,b,c,d,e,f,g,h,i\n" + "0,0,0,0,0,0,0,0,0\n" * 6)
    fill = {"bad": tmp_path / "bad.json", "data": tmp_path / "data.csv", "tmp": tmp_path, "ctl": path,
            "wide": tmp_path / "wide.csv"}
    out = run_cli(*[a.format(**fill) for a in args], cwd=tmp_path)
    assert out.returncode == 2, (out.stdout, out.stderr)
    assert message in out.stderr and "Traceback" not in out.stderr


def test_check_with_a_controller_starts_from_the_stated_initial_belief(run_cli, tmp_path):
    """maze_2, a horizon-5 controller: `--initial 14` (the goal state) gives 1, not the value at the
    model's b0; `--initial robust` on a model without first-mode counts exits 2 with one message, and on
    one with counts covers the set, its delta in the confidence."""
    out = run_cli("synthesize", MAZE, 'Pmax=? [ F<=5 "goal" ]', "--out", tmp_path / "c4.json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    out = run_cli("check", MAZE, 'P=? [ F<=5 "goal" ]', "--controller", tmp_path / "c4.json", "--initial", "14",
                  "--json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    prop = json.loads(out.stdout)["properties"][0]
    assert prop["upper"] == 1.0 and prop["lower"] > 1 - 1e-9
    assert prop["details"]["initial"] == {"kind": "stated", "b0": {"14": 1.0}}
    out = run_cli("check", MAZE, 'P=? [ F<=5 "goal" ]; P=? [ F<=3 "goal" ]', "--controller", tmp_path / "c4.json",
                  "--initial", "robust", cwd=tmp_path)
    assert out.returncode == 2, (out.stdout, out.stderr)
    assert out.stderr.count("needs the first-mode counts") == 1 and "Traceback" not in out.stderr
    doc = json.loads(PAPER.read_text())
    doc["metadata"] = {"initial_counts": [4, 1, 0]}
    (tmp_path / "counted.json").write_text(json.dumps(doc))
    out = run_cli("synthesize", tmp_path / "counted.json", 'Pmax=? [ F<=3 "Fail" ]', "--out", tmp_path / "v.json",
                  "--episodes", 300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    runs = {}
    for initial in ("robust", "s0", "s1"):
        out = run_cli("check", tmp_path / "counted.json", 'P=? [ F<=3 "Fail" ]', "--controller", tmp_path / "v.json",
                      "--initial", initial, "--json", "--episodes", 300, cwd=tmp_path)
        assert out.returncode == 0, out.stderr
        runs[initial] = json.loads(out.stdout)["properties"][0]
    robust = runs["robust"]
    d = robust["details"]
    assert d["initial"]["kind"] == "robust" and d["initial_delta"] > 0
    assert robust["confidence"] == pytest.approx(1 - d["initial_delta"] - d["check_delta"])
    # the set holds both corners' exact sides
    for corner in ("s0", "s1"):
        exact_side = "lower" if runs[corner]["details"]["certificate"]["bound_side"] == "upper" else "upper"
        assert (robust["lower"] <= runs[corner]["lower"] + 1e-12) if exact_side == "lower" \
            else (runs[corner]["upper"] <= robust["upper"] + 1e-12)


def test_a_bound_names_the_safe_optimum_and_an_unbounded_fsc_has_no_horizon(run_cli, tmp_path):
    """`P<=p` synthesises the maximiser (the worst case its verdict needs) and says how to ask for the safe
    controller; a discrete unbounded until gets a finite-state controller without a horizon, replayed by run."""
    out = run_cli("synthesize", MAZE, 'P<=0.9 [ !"bad" U "goal" ]', "--out", tmp_path / "u.json",
                  "--time-limit", 5, "--memory-limit", 1024, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "worst case" in out.stdout and "Pmin=?" in out.stdout and "no horizon" in out.stdout
    doc = json.loads((tmp_path / "u.json").read_text())
    assert doc["version"] == 2 and doc["horizon"] is None and doc["policy"]["type"] == "fsc"
    assert doc["certificate"]["exact"] and doc["certificate"]["lower"] >= doc["certificate"]["checker"]["lower"] - 1e-9
    obs = doc["filter"]["observations"]
    (tmp_path / "z.csv").write_text("observation\n" + "\n".join([obs[0]] * 6) + "\n")
    out = run_cli("run", tmp_path / "u.json", tmp_path / "z.csv", "--out", tmp_path / "z.json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert len(json.loads((tmp_path / "z.json").read_text())["steps"]) == 5


def test_synthesize_refuses_a_bad_memory_limit(run_cli, tmp_path):
    out = run_cli("synthesize", MAZE, 'Pmax=? [ F "goal" ]', "--out", tmp_path / "x.json", "--memory-limit", -5,
                  cwd=tmp_path)
    assert out.returncode == 2 and "memory" in out.stderr and "Traceback" not in out.stderr
