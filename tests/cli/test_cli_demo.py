"""`pctl-varpomdp demo` (reduced: few iterations) through a subprocess: report shape and files."""

from __future__ import annotations

import json

from pctl_varpomdp.checking.result import CheckResult
from pctl_varpomdp.cli.demo import _result_line
from pctl_varpomdp.examples import driving
from pctl_varpomdp.logic import parse_properties
from pctl_varpomdp.model.io import load_model


def test_demo_json_report(run_cli, tmp_path):
    # 40 iterations: a model of a few modes (10 give ~16, whose exhaustive blind searches dominate the run)
    cmd = ["demo", "--iterations", "40", "--chains", "1",
           "--seed", "3", "--episodes", "200", "--more-data", "10", "--json", "--out", str(tmp_path)]
    proc = run_cli(*cmd)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    names = [p.name for p in parse_properties(driving.DRIVING_PCTL).properties]
    assert [r["name"] for r in report["properties"]] == names
    assert set(report["policies"]) == set(driving.ACTIONS)
    learning = report["learning"]
    assert learning["true_num_modes"] == 4 and learning["num_modes"] >= 1
    assert 0.0 <= learning["hamming_distance"] <= 1.0
    for results in [report["properties"], *report["policies"].values()]:
        for r in results:
            assert r["error"] is None, r
            assert r["lower"] <= r["estimate"] <= r["upper"]
            assert (r["verdict"] is None) == ("=?" in r["formula"])
            assert r["verdict"] in (None, "satisfied", "violated", "unknown")
    for r in report["properties"]:   # every unknown verdict of the learned model is projected
        assert (r["verdict"] == "unknown") == ("data_needed" in r["details"]), r
    more = report["more_data"]
    assert isinstance(more["stopped"], str)
    assert all(rnd["total_multiple"] <= 10 and rnd["demonstrations"] > 0 for rnd in more["rounds"])
    assert (tmp_path / "model-more-data.json").exists() == bool(more["rounds"])
    if more["rounds"]:
        bigger = load_model(tmp_path / "model-more-data.json")
        assert sum(u["series"] for u in bigger.metadata["updates"]) == sum(r["demonstrations"] for r in more["rounds"])
        _update_replays_the_rounds(run_cli, tmp_path, more, bigger)
    model = load_model(tmp_path / "model.json")
    assert model.num_states == learning["num_modes"]
    assert (tmp_path / "segmentation.json").exists() and (tmp_path / "data" / "truth.json").exists()


def _update_replays_the_rounds(run_cli, out, more, bigger):
    """`pctl-varpomdp update` on each round's files reproduces model-more-data.json bit for bit, and its
    check the demo's brackets (the loop and the subcommand run the same library function)."""
    import numpy as np

    from pctl_varpomdp.checking import check_properties
    from pctl_varpomdp.examples.more_data import round_directory

    current = out / "model.json"
    for i in range(len(more["rounds"])):
        files = sorted(round_directory(out / "data", i).glob("extra_*.csv"))
        proc = run_cli("update", current, *files, "--action-column", "action", "--out", out / f"updated{i}.json",
                       "--quiet")
        assert proc.returncode == 0, proc.stderr
        current = out / f"updated{i}.json"
    updated = load_model(current)
    for kind in ("transitions", "transitions_lower", "transitions_upper"):
        for a, b in zip(getattr(updated, kind), getattr(bigger, kind)):
            assert a.data.tobytes() == b.data.tobytes()
    assert updated.initial_belief.tobytes() == bigger.initial_belief.tobytes()
    assert updated.metadata["transition_counts"] == bigger.metadata["transition_counts"]
    results = check_properties(updated, parse_properties(driving.DRIVING_PCTL), seed=3, episodes=200)
    for r, want in zip(results, more["rounds"][-1]["properties"]):
        assert (r.lower, r.upper, r.verdict) == (want["lower"], want["upper"], want["verdict"]), r.name
    assert np.all([u["files"] for u in updated.metadata["updates"]])


def test_demo_text_report_sections(run_cli):
    cmd = ["demo", "--iterations", "5", "--chains", "1",
           "--episodes", "100", "--more-data", "0", "--quiet"]
    proc = run_cli(*cmd)
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    for fragment in ("modes: sampler", "Hamming distance", "true 4", "labels (majority overlap with the ground truth)",
                     "over all policies", "point estimate alone", "policy: always 'steering_torque'", "time: learning"):
        assert fragment in out, fragment
    names = [p.name for p in parse_properties(driving.DRIVING_PCTL).properties]
    # every property appears once per section (all policies, point model, three actions)
    for name in names:
        assert out.count(f"  {name} ") == 5, name
    assert proc.stderr == ""


def test_demo_rejects_bad_options(run_cli):
    cmd = ["demo", "--iterations", "0"]
    proc = run_cli(*cmd)
    assert proc.returncode == 2 and "--iterations" in proc.stderr and "Traceback" not in proc.stderr


def test_demo_out_that_cannot_be_created_is_a_usage_error(run_cli, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    proc = run_cli("demo", "--out", blocker / "sub", "--iterations", "2", "--quiet")
    assert proc.returncode == 2
    assert "--out" in proc.stderr and "Traceback" not in proc.stderr


def test_result_line_shows_the_brackets_confidence_beside_the_verdicts():
    r = CheckResult(name="b", formula='P<=0.1 [ F<=5 "off_lane" ]', verdict="satisfied", lower=0.04, upper=0.05,
                    estimate=0.045, confidence=1.0, bracket_confidence=0.99)
    assert "conf 1.0  bracket conf 0.99" in _result_line(r)
