"""`pctl-varpomdp label` changes names only (every number bit-identical) and refuses reserved names;
`pctl-varpomdp update` adds counts of new series (subprocess runs on a model learned from the shipped
driving data with its true segmentation, about 1 s)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pctl_varpomdp.examples import driving
from pctl_varpomdp.model.counts import recorded_counts, recorded_initial_counts
from pctl_varpomdp.model.intervals import estimate_transitions
from pctl_varpomdp.model.io import load_model

DRIVING = Path(__file__).resolve().parents[2] / "specs" / "driving"
DATA = sorted(str(p) for p in DRIVING.glob("demo_*.csv"))


@pytest.fixture(scope="module")
def learned(run_cli, tmp_path_factory):
    """The driving model learned from the true segmentation (order 1: row 0 conditions)."""
    tmp = tmp_path_factory.mktemp("label")
    truth = json.loads((DRIVING / "truth.json").read_text())
    seg = {"num_modes": 4, "series": [{"source": p, "modes": [-1] + s["modes"][1:]}
                                      for p, s in zip(DATA, truth["series"])]}
    (tmp / "seg.json").write_text(json.dumps(seg))
    proc = run_cli("learn", *DATA, "--order", "1", "--action-column", "action", "--given-segmentation", "seg.json",
                   "--out", "model.json", "--quiet", cwd=tmp)
    assert proc.returncode == 0, proc.stderr
    return tmp


def _numbers(obj, skip=("labelling",)):
    """Every number of a JSON document in document order, as written (strings: bit-exact)."""
    if isinstance(obj, dict):
        return [x for k, v in obj.items() if k not in skip for x in _numbers(v, skip)]
    if isinstance(obj, list):
        return [x for v in obj for x in _numbers(v, skip)]
    return [obj] if isinstance(obj, str) and obj[:1] in "-0123456789" and obj[-1:].isdigit() else []


def _raw(path):
    return json.loads(Path(path).read_text(), parse_float=str, parse_int=str)


def test_label_renames_and_labels_without_changing_a_number(run_cli, learned):
    proc = run_cli("label", "model.json", "--mode", "m3=right", "--mode", "2=off", "--label", "danger=off,m1",
                   "--label", "off_lane=off", "--out", "named.json", cwd=learned)
    assert proc.returncode == 0, proc.stderr
    before, after = load_model(learned / "model.json"), load_model(learned / "named.json")
    assert after.states == ("m0", "m1", "off", "right")
    assert after.labels["danger"].tolist() == [False, True, True, False]
    assert after.labels["off_lane"].tolist() == [False, False, True, False] and before.labels == {}
    assert _numbers(_raw(learned / "model.json")) == _numbers(_raw(learned / "named.json"))
    for kind in ("transitions", "transitions_lower", "transitions_upper"):
        for a, b in zip(getattr(before, kind), getattr(after, kind)):
            assert a.data.tobytes() == b.data.tobytes() and a.indices.tobytes() == b.indices.tobytes()
    for a, b in [(before.initial_belief, after.initial_belief), (before.initial_history, after.initial_history),
                 (before.observations.lags, after.observations.lags),
                 (before.observations.covs, after.observations.covs),
                 (before.observations.offsets, after.observations.offsets)]:
        assert a.tobytes() == b.tobytes()
    assert after.delta == before.delta
    entry = after.metadata["labelling"][-1]
    assert entry["renamed"] == {"m2": "off", "m3": "right"} and entry["labels"]["danger"] == ["m1", "off"]
    # segmentation files keep integer ids: the renamed model segments exactly as the original
    for name in ("model", "named"):
        assert run_cli("segment", f"{name}.json", DATA[0], "--action-column", "action", "--out", f"{name}-seg.json",
                       "--quiet", cwd=learned).returncode == 0
    assert (learned / "model-seg.json").read_text() == (learned / "named-seg.json").read_text()


@pytest.mark.parametrize("args, message", [
    (["--mode", "m1=init"], "mode name 'init' is reserved"),
    (["--label", "true=m1"], "label 'true' is reserved"),
    (["--label", "deadlock=m0"], "label 'deadlock' is reserved"),
    (["--mode", "m1=m0"], "repeat 'm0'"),
    (["--mode", "m9=x"], "'m9' is not a mode of the model"),
    (["--label", "x=m1,nope"], "'nope' is not a mode"),
    (["--mode", "m1"], "expected NAME=VALUE"),
    (["--mode", "m1=two words"], "is not a name"),
    ([], "nothing to do"),
])
def test_label_refuses_bad_names_with_exit_2(run_cli, learned, args, message):
    proc = run_cli("label", "model.json", *args, "--out", "bad.json", cwd=learned)
    assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert not (learned / "bad.json").exists()


def test_update_adds_the_counts_of_new_series(run_cli, learned):
    extra = driving.write_demonstrations(driving.extra_demonstrations(3, length=200), learned / "extra",
                                         prefix="extra")
    proc = run_cli("update", "model.json", *extra, "--action-column", "action", "--out", "more.json", cwd=learned)
    assert proc.returncode == 0, proc.stderr
    before, after = load_model(learned / "model.json"), load_model(learned / "more.json")
    added = recorded_counts(after) - recorded_counts(before)
    assert added.sum() == 3 * 198 and np.all(added >= 0)     # row 0 of each series conditions (order 1)
    assert recorded_initial_counts(after).sum() == 9 and after.delta == before.delta
    # the intervals are those of the summed counts at the model's delta, N = every row pair seen
    assert after.metadata["counted_transitions"] == before.metadata["counted_transitions"] + 3 * 199
    est = estimate_transitions(recorded_counts(after), before.delta,
                               max_samples=after.metadata["counted_transitions"])
    np.testing.assert_array_equal(np.stack([m.toarray() for m in after.transitions_upper]), est.upper)
    np.testing.assert_array_equal(np.stack([m.toarray() for m in after.transitions_lower]), est.lower)
    (update,) = after.metadata["updates"]
    assert update["files"] == [str(p) for p in extra] and update["rows"] == 600
    assert after.observations.lags.tobytes() == before.observations.lags.tobytes()
    proc = run_cli("update", "model.json", *extra, "--out", "more2.json", cwd=learned)
    assert proc.returncode == 2 and "--action-column" in proc.stderr


def test_segment_truth_from_a_file_and_from_a_column_agree(run_cli, learned):
    truth = json.loads((DRIVING / "truth.json").read_text())
    proc = run_cli("segment", "model.json", *DATA[:2], "--action-column", "action", "--truth",
                   str(DRIVING / "truth.json").replace("truth.json", "two.json"), "--out", "s.json", cwd=learned)
    assert proc.returncode == 2 and "no such file" in proc.stderr
    (learned / "two.json").write_text(json.dumps({**truth, "series": truth["series"][:2]}))
    with_column = []
    for i, path in enumerate(DATA[:2]):   # the same annotations as a text column of the data files
        lines = Path(path).read_text().splitlines()
        names = [truth["modes"][m] for m in truth["series"][i]["modes"]]
        rows = [lines[0] + ",behaviour"] + [f"{line},{n}" for line, n in zip(lines[1:], names)]
        (learned / f"annotated{i}.csv").write_text("\n".join(rows) + "\n")
        with_column.append(f"annotated{i}.csv")
    by_file = run_cli("segment", "model.json", *DATA[:2], "--action-column", "action", "--truth", "two.json",
                      "--out", "by-file.json", cwd=learned)
    by_column = run_cli("segment", "model.json", *with_column, "--action-column", "action", "--truth", "behaviour",
                        "--out", "by-column.json", cwd=learned)
    assert by_file.returncode == 0 and by_column.returncode == 0, by_file.stderr + by_column.stderr
    a = json.loads((learned / "by-file.json").read_text())["truth"]
    b = json.loads((learned / "by-column.json").read_text())["truth"]
    assert a["hamming"] == b["hamming"] < 0.05 and a["matching"] == b["matching"]
    assert a["matching"]["m3"] == "off_lane"        # the learner's m3 is the simulator's off-lane mode
    assert [s["rows"] for s in a["series"]] == [399, 399] and "Hamming distance" in by_file.stdout
    bad = run_cli("segment", "model.json", *DATA[:1], "--action-column", "action", "--truth", "nope", "--out",
                  "x.json", cwd=learned)
    assert bad.returncode == 2 and "no column named 'nope'" in bad.stderr


def test_segment_plot(run_cli, learned):
    pytest.importorskip("matplotlib")
    proc = run_cli("segment", "model.json", *DATA[:2], "--action-column", "action", "--plot", "seg.png",
                   "--out", "s.json", "--quiet", cwd=learned)
    assert proc.returncode == 0, proc.stderr
    assert (learned / "seg.png").read_bytes()[:4] == b"\x89PNG"


def test_check_initial_from_the_command_line(run_cli, learned):
    assert run_cli("label", "model.json", "--label", "off_lane=m3", "--out", "off.json", cwd=learned).returncode == 0
    prop = 'P<=0.5 [ F<=5 "off_lane" ]'
    robust = run_cli("check", "off.json", prop, "--initial", "robust", "--json", "--no-data-needed", cwd=learned)
    assert robust.returncode in (0, 3), robust.stderr
    doc = json.loads(robust.stdout)
    (r,) = doc["properties"]
    assert r["method"] == "robust-initial-bounds" and r["confidence"] == pytest.approx(0.98)
    assert r["details"]["initial"]["kind"] == "robust" and doc["joint_confidence"] == pytest.approx(0.98)
    assert not any("initial belief b0, an estimate" in c for c in doc.get("conditional_on", []))
    stated = run_cli("check", "off.json", prop, "--initial", "m0", "--exact-only", cwd=learned)
    assert "initial belief stated as an assumption: m0=1" in stated.stdout, stated.stdout
    bad = run_cli("check", "off.json", prop, "--initial", "m0=0.5", cwd=learned)
    assert bad.returncode == 2 and "sum to 0.5" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.parametrize("option", ["--label", "--mode"])
def test_an_option_given_twice_for_the_same_name_is_refused(run_cli, tmp_path, option):
    model = tmp_path / "m.json"
    model.write_text((Path(__file__).resolve().parents[2] / "specs" / "paper-example.json").read_text())
    values = ["x=s0", "x=s1"] if option == "--label" else ["s0=a", "s0=b"]
    proc = run_cli("label", str(model), option, values[0], option, values[1], "--out", str(tmp_path / "l.json"))
    assert proc.returncode == 2 and "given twice" in proc.stderr and not (tmp_path / "l.json").exists()


def test_segment_truth_naming_an_observed_channel_says_so(run_cli, learned):
    proc = run_cli("segment", "model.json", DATA[0], "--action-column", "action", "--truth", "lh_x",
                   "--out", "channel-as-truth.json", cwd=learned)
    assert proc.returncode == 2 and "one of the channels the model observes" in proc.stderr, proc.stderr
    assert "no channel" not in proc.stderr and not (learned / "channel-as-truth.json").exists()
