"""Malformed model files: every problem is a ModelError naming its JSON path, all reported together."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pctl_varpomdp.errors import ModelError
from pctl_varpomdp.model.io import load_model, model_from_dict, save_model

# Inline copies of the paper example (the files in specs/ may evolve).
POMDP = {
    "format": "var-pomdp/1", "name": "paper-example",
    "states": ["s0", "s1", "s2"], "actions": ["a1", "a2"],
    "labels": {"Fail": ["s2"], "on_lane": ["s0", "s1"]},
    "transitions": {
        "a1": [[0.2, 0.7, 0.1], [0.2, 0.5, 0.3], [0.0, 0.0, 1.0]],
        "a2": [[0.3, 0.5, 0.2], [0.25, 0.65, 0.1], [0.0, 0.0, 1.0]],
    },
    "initial": {"belief": {"s0": 1.0}, "history": [[0.0, 0.0]]},
    "observations": {"dim": 2, "order": 1, "modes": {
        "s0": {"lags": [[[0.8, 0.1], [0.0, 0.8]]], "offset": [0.5, 0.0], "cov": [[0.1, 0.02], [0.02, 0.1]]},
        "s1": {"lags": [[[0.3, -0.4], [0.4, 0.3]]], "offset": [0.0, 0.5], "cov": [[0.2, 0.0], [0.0, 0.05]]},
        "s2": {"lags": [[[0.0, 0.0], [0.0, 0.0]]], "offset": [2.0, 2.0], "cov": [[0.5, 0.0], [0.0, 0.5]]},
    }},
}
MDP = {
    "format": "var-pomdp/1", "name": "paper-example-mdp",
    "states": ["s0", "s1", "s2"], "actions": ["a1", "a2"],
    "labels": {"Fail": ["s2"], "on_lane": ["s0", "s1"]},
    "transitions": {
        "a1": {"rows": [0, 0, 0, 1, 1, 1, 2], "cols": [0, 1, 2, 0, 1, 2, 2],
               "probs": [0.2, 0.7, 0.1, 0.2, 0.5, 0.3, 1.0],
               "lower": [0.15, 0.65, 0.05, 0.15, 0.45, 0.25, 0.95],
               "upper": [0.25, 0.75, 0.15, 0.25, 0.55, 0.35, 1.0]},
        "a2": [[0.3, 0.5, 0.2], [0.25, 0.65, 0.1], [0.0, 0.0, 1.0]],
    },
    "initial": {"belief": {"s0": 1.0}},
}


def _set(path, value):
    """Mutation setting obj[path...] = value (path a tuple of keys/indices)."""
    def mutate(obj):
        target = obj
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value
    return mutate


def _delete(*path):
    def mutate(obj):
        target = obj
        for key in path[:-1]:
            target = target[key]
        del target[path[-1]]
    return mutate


def _append(path, value):
    def mutate(obj):
        target = obj
        for key in path:
            target = target[key]
        target.append(value)
    return mutate


def _both(*mutations):
    def mutate(obj):
        for m in mutations:
            m(obj)
    return mutate


A1 = ("transitions", "a1")
MODE = ("observations", "modes")

# (id, base, mutation, expected path, text the message must contain)
CASES = [
    ("row-sum-dense", POMDP, _set(A1 + (2, 2), 0.93), "transitions.a1[2]",
     "row sums to 0.93, expected 1 within 1e-09"),
    ("row-sum-sparse", MDP, _set(A1 + ("probs", 0), 0.1), "transitions.a1[0]", "row sums to 0.9,"),
    ("empty-row", MDP, _both(*[_set(A1 + (k,), MDP["transitions"]["a1"][k][:6])
                               for k in ("rows", "cols", "probs", "lower", "upper")]),
     "transitions.a1[2]", "no successors"),
    ("cov-not-pd", POMDP, _set(MODE + ("s1", "cov"), [[1.0, 2.0], [2.0, 1.0]]), "observations.modes.s1.cov",
     "not positive definite"),
    ("cov-not-symmetric", POMDP, _set(MODE + ("s1", "cov"), [[1.0, 0.5], [0.0, 1.0]]),
     "observations.modes.s1.cov", "not symmetric"),
    ("cov-nan", POMDP, _set(MODE + ("s1", "cov", 0, 0), float("nan")), "observations.modes.s1.cov", "NaN"),
    ("label-unknown-state", POMDP, _append(("labels", "Fail"), "s9"), "labels.Fail[1]", "unknown state 's9'"),
    ("label-not-list", POMDP, _set(("labels", "Fail"), "s2"), "labels.Fail", "expected a list"),
    ("labels-not-object", POMDP, _set(("labels",), ["Fail"]), "labels", "expected an object"),
    ("belief-unknown-state", POMDP, _set(("initial", "belief", "s9"), 0.0), "initial.belief.s9", "unknown state"),
    ("mode-unknown-state", POMDP, _set(MODE + ("s9",), POMDP["observations"]["modes"]["s0"]),
     "observations.modes.s9", "unknown state"),
    ("mode-missing", POMDP, _delete(*MODE, "s2"), "observations.modes", "no observation mode for state(s) s2"),
    ("dense-row-short", POMDP, _set(A1 + (1,), [0.5, 0.5]), "transitions.a1[1]", "expected 3 entries, got 2"),
    ("dense-rows-missing", POMDP, _set(A1, [[0.2, 0.7, 0.1], [0.2, 0.5, 0.3]]), "transitions.a1",
     "expected 3×3, got 2×3"),
    ("lags-shape", POMDP, _set(MODE + ("s0", "lags"), [[0.8, 0.1], [0.0, 0.8]]), "observations.modes.s0.lags",
     "expected"),
    ("offset-shape", POMDP, _set(MODE + ("s0", "offset"), [0.5, 0.0, 1.0]), "observations.modes.s0.offset",
     "expected 2, got 3"),
    ("cov-shape", POMDP, _set(MODE + ("s0", "cov"), [[1.0]]), "observations.modes.s0.cov", "expected"),
    ("history-shape", POMDP, _set(("initial", "history"), [[0.0, 0.0], [0.0, 0.0]]), "initial.history",
     "expected 1×2, got 2×2"),
    ("history-nan", POMDP, _set(("initial", "history"), [[0.0, float("inf")]]), "initial.history[0][1]", "finite"),
    ("history-without-observations", MDP, _set(("initial", "history"), [[0.0]]), "initial.history",
     "no observations section"),
    ("nan-probability", POMDP, _set(A1 + (0, 0), float("nan")), "transitions.a1[0][0]", "finite number, got nan"),
    ("inf-lower", MDP, _set(A1 + ("lower", 2), float("inf")), "transitions.a1.lower[2]", "finite"),
    ("offset-nan", POMDP, _set(MODE + ("s0", "offset", 1), float("nan")), "observations.modes.s0.offset", "NaN"),
    ("negative-probability", POMDP, _set(A1 + (0,), [-0.1, 1.0, 0.1]), "transitions.a1[0][0]",
     "negative probability -0.1"),
    ("probability-above-one", POMDP, _set(A1 + (0,), [-0.5, 1.5, 0.0]), "transitions.a1[0][1]",
     "probability 1.5 is greater than 1"),
    ("lower-above-upper", MDP, _set(A1 + ("lower", 0), 0.3), "transitions.a1.lower[0]",
     "greater than upper bound"),
    ("point-outside-interval", MDP, _set(A1 + ("upper", 1), 0.68), "transitions.a1.probs[1]",
     "point estimate 0.7 outside its interval [0.65, 0.68]"),
    ("interval-lower-sum", MDP, _set(A1 + ("lower",), [0.2, 0.7, 0.15, 0.15, 0.45, 0.25, 0.95]),
     "transitions.a1[0]", "lower bounds sum to 1.05 > 1"),
    ("interval-upper-sum", MDP, _set(A1 + ("upper",), [0.2, 0.7, 0.05, 0.25, 0.55, 0.35, 1.0]),
     "transitions.a1[0]", "upper bounds sum to 0.95 < 1"),
    ("belief-sum", POMDP, _set(("initial", "belief", "s0"), 0.9), "initial.belief", "sums to 0.9"),
    ("belief-negative", POMDP, _both(_set(("initial", "belief", "s0"), 1.2), _set(("initial", "belief", "s1"), -0.2)),
     "initial.belief.s1", "negative probability"),
    ("belief-not-number", POMDP, _set(("initial", "belief", "s0"), "1"), "initial.belief.s0",
     "expected a probability"),
    ("belief-list-length", POMDP, _set(("initial", "belief"), [1.0, 0.0]), "initial.belief", "expected 3, got 2"),
    ("duplicate-state", POMDP, _append(("states",), "s0"), "states[3]", "duplicate state name 's0'"),
    ("duplicate-action", POMDP, _append(("actions",), "a1"), "actions[2]", "duplicate action name 'a1'"),
    ("no-states", POMDP, _set(("states",), []), "states", "at least one state"),
    ("state-not-string", POMDP, _set(("states", 0), 7), "states[0]", "non-empty string"),
    ("missing-format", POMDP, _delete("format"), "format", "required key is missing"),
    ("missing-states", POMDP, _delete("states"), "states", "required key is missing"),
    ("missing-actions", POMDP, _delete("actions"), "actions", "required key is missing"),
    ("missing-transitions", POMDP, _delete("transitions"), "transitions", "required key is missing"),
    ("missing-initial", POMDP, _delete("initial"), "initial", "required key is missing"),
    ("missing-belief", POMDP, _delete("initial", "belief"), "initial.belief", "required key is missing"),
    ("missing-dim", POMDP, _delete("observations", "dim"), "observations.dim", "required key is missing"),
    ("missing-cov", POMDP, _delete(*MODE, "s0", "cov"), "observations.modes.s0.cov", "required key is missing"),
    ("missing-cols", MDP, _delete(*A1, "cols"), "transitions.a1.cols", "required key is missing"),
    ("wrong-format", POMDP, _set(("format",), "var-pomdp/2"), "format", "expected 'var-pomdp/1'"),
    ("unknown-top-level-key", POMDP, _set(("colour",), "red"), "colour", "allowed keys: format, name"),
    ("unknown-initial-key", POMDP, _set(("initial", "state"), "s0"), "initial.state", "allowed keys: belief"),
    ("unknown-mode-key", POMDP, _set(MODE + ("s0", "mean"), [0, 0]), "observations.modes.s0.mean", "unknown key"),
    ("duplicate-sparse-entry", MDP, _both(*[_append(A1 + (k,), v) for k, v in
                                            (("rows", 0), ("cols", 1), ("probs", 0.0), ("lower", 0.0),
                                             ("upper", 0.0))]),
     "transitions.a1.rows[7]", "duplicate entry for (row 0, col 1)"),
    ("index-out-of-range", MDP, _set(A1 + ("cols", 0), 5), "transitions.a1.cols[0]", "out of range 0..2"),
    ("negative-index", MDP, _set(A1 + ("rows", 0), -1), "transitions.a1.rows[0]", "out of range"),
    ("non-integer-index", MDP, _set(A1 + ("cols", 0), 1.5), "transitions.a1.cols[0]", "integer"),
    ("string-probability", MDP, _set(A1 + ("probs", 0), "0.2"), "transitions.a1.probs[0]", "expected a number"),
    ("null-probability", POMDP, _set(A1 + (0, 0), None), "transitions.a1[0][0]", "got null"),
    ("sparse-lengths", MDP, _set(A1 + ("probs",), [0.2, 0.7]), "transitions.a1.probs", "expected 7, got 2"),
    ("only-lower", MDP, _delete(*A1, "upper"), "transitions.a1", "both 'lower' and 'upper'"),
    ("transitions-not-object", POMDP, _set(("transitions",), []), "transitions", "expected an object"),
    ("missing-action", POMDP, _delete("transitions", "a2"), "transitions.a2", "required key is missing"),
    ("unknown-action", POMDP, _set(("transitions", "a3"), POMDP["transitions"]["a2"]), "transitions.a3",
     "allowed keys: a1, a2"),
    ("action-not-matrix", POMDP, _set(A1, "identity"), "transitions.a1", "expected a matrix"),
    ("dim-zero", POMDP, _set(("observations", "dim"), 0), "observations.dim", "at least 1"),
    ("order-negative", POMDP, _set(("observations", "order"), -1), "observations.order", "at least 0"),
    ("dim-not-integer", POMDP, _set(("observations", "dim"), 2.5), "observations.dim", "expected an integer"),
    ("delta-range", MDP, _set(("delta",), 1.5), "delta", "must lie in (0, 1)"),
    ("delta-type", MDP, _set(("delta",), "0.05"), "delta", "expected a number"),
    ("metadata-not-object", MDP, _set(("metadata",), [1]), "metadata", "expected an object"),
    ("name-not-string", MDP, _set(("name",), 3), "name", "expected a string"),
]


@pytest.mark.parametrize("base, mutate, path, text", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_malformed_model_names_path(base, mutate, path, text):
    obj = copy.deepcopy(base)
    mutate(obj)
    with pytest.raises(ModelError) as info:
        model_from_dict(obj, source="model.json")
    err = info.value
    assert any(p == path and text in m for p, m in err.problems), err.problems
    assert f"{path}: " in str(err) and str(err).startswith("model.json: ")


def test_valid_bases_load():
    for base in (POMDP, MDP):
        model_from_dict(copy.deepcopy(base))


def test_top_level_not_object():
    with pytest.raises(ModelError, match="top level must be a JSON object, got an array"):
        model_from_dict([1, 2])


def test_all_problems_reported_together():
    obj = copy.deepcopy(POMDP)
    _both(_set(A1 + (2, 2), 0.93), _append(("labels", "Fail"), "s9"),
          _set(MODE + ("s1", "cov"), [[1.0, 2.0], [2.0, 1.0]]), _set(("colour",), 1),
          _set(("initial", "belief", "s0"), 0.5), _set(("transitions", "a2", 0, 0), float("nan")))(obj)
    with pytest.raises(ModelError) as info:
        model_from_dict(obj)
    paths = [p for p, _ in info.value.problems]
    assert set(paths) == {"transitions.a1[2]", "labels.Fail[1]", "observations.modes.s1.cov", "colour",
                          "initial.belief", "transitions.a2[0][0]"}
    assert str(info.value).startswith("6 problems:")


def test_many_bad_rows_are_capped():
    S = 30
    obj = {"format": "var-pomdp/1", "states": [f"s{i}" for i in range(S)], "actions": ["a"],
           "transitions": {"a": {"rows": list(range(S)), "cols": list(range(S)), "probs": [0.5] * S}},
           "initial": {"belief": {"s0": 1}}}
    with pytest.raises(ModelError) as info:
        model_from_dict(obj)
    problems = info.value.problems
    assert len(problems) == 11
    assert problems[-1] == ("transitions.a", "... and 20 more rows not summing to 1")


# -- files ----------------------------------------------------------------------

def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text) if isinstance(text, str) else path.write_bytes(text)
    return path


@pytest.mark.parametrize("name, content, text", [
    ("bad.json", '{"format": "var-pomdp/1",\n  "states": [1,,]}', "not valid JSON: Expecting value at line 2, column 16"),
    ("empty.json", "", "not valid JSON: Expecting value at line 1, column 1"),
    ("latin.json", b'{"name": "\xe9"}', "not a UTF-8 text file"),
    ("top.json", "[1, 2]", "top level must be a JSON object"),
    ("dup.json", '{"format": "var-pomdp/1", "format": "var-pomdp/1"}', "format: duplicate key"),
    ("model.yaml", "states: []", "unsupported model file type '.yaml'"),
    ("junk.npz", b"not a zip archive", "not a readable .npz archive"),
])
def test_bad_files(tmp_path, name, content, text):
    path = _write(tmp_path, name, content)
    with pytest.raises(ModelError) as info:
        load_model(path)
    assert text in str(info.value) and str(path) in str(info.value)


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(ModelError, match="file not found"):
        load_model(tmp_path / "absent.json")
    (tmp_path / "dir.json").mkdir()
    with pytest.raises(ModelError, match="is a directory"):
        load_model(tmp_path / "dir.json")


def test_corrupted_npz_content_is_validated(tmp_path):
    model = model_from_dict(copy.deepcopy(MDP))
    save_model(model, tmp_path / "ok.npz")
    with np.load(tmp_path / "ok.npz") as archive:
        arrays = {k: archive[k] for k in archive.files}
    arrays["t0_probs"] = arrays["t0_probs"].copy()
    arrays["t0_probs"][0] = 0.1
    arrays["initial_belief"] = np.array([0.5, 0.0, 0.0])
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(ModelError) as info:
        load_model(tmp_path / "bad.npz")
    paths = {p for p, _ in info.value.problems}
    assert {"transitions.a1[0]", "transitions.a1[0][0]", "initial.belief"} <= paths
    del arrays["t1_indices"]
    np.savez(tmp_path / "missing.npz", **arrays)
    with pytest.raises(ModelError, match="npz:t1_indices: entry is missing"):
        load_model(tmp_path / "missing.npz")


# -- CLI ------------------------------------------------------------------------

def _model_file(tmp_path, base, mutation=None, name="m.json"):
    obj = copy.deepcopy(base)
    if mutation is not None:
        mutation(obj)
    return _write(tmp_path, name, json.dumps(obj))


CLI_CASES = [c for c in CASES if c[0] in {
    "row-sum-dense", "cov-not-pd", "label-unknown-state", "lower-above-upper", "duplicate-sparse-entry"}]


@pytest.mark.parametrize("base, mutate, path, text", [c[1:] for c in CLI_CASES], ids=[c[0] for c in CLI_CASES])
def test_cli_info_reports_path(run_cli, tmp_path, base, mutate, path, text):
    proc = run_cli("info", _model_file(tmp_path, base, mutate))
    assert proc.returncode == 2
    assert f"{path}: " in proc.stderr and text in proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""


def test_cli_info_bad_files(run_cli, tmp_path):
    for args, text in [((tmp_path / "absent.json",), "file not found"),
                       ((_write(tmp_path, "bad.json", "{\n  \"a\": }"),), "line 2, column 8")]:
        proc = run_cli("info", *args)
        assert proc.returncode == 2 and text in proc.stderr and "Traceback" not in proc.stderr


def test_cli_info_json_lists_all_problems(run_cli, tmp_path):
    bad = _model_file(tmp_path, POMDP, _both(_set(A1 + (2, 2), 0.93), _append(("labels", "Fail"), "s9")))
    proc = run_cli("info", bad, "--json")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    out = json.loads(proc.stdout)
    assert out["valid"] is False
    assert {p["path"] for p in out["problems"]} == {"transitions.a1[2]", "labels.Fail[1]"}


def test_cli_info_summary(run_cli, tmp_path):
    proc = run_cli("info", _model_file(tmp_path, MDP, _set(("delta",), 0.05)))
    assert proc.returncode == 0, proc.stderr
    assert "interval bounds (delta = 0.05)" in proc.stdout and "fully observable (MDP)" in proc.stdout
    assert "Fail (1 state), on_lane (2 states)" in proc.stdout
    proc = run_cli("info", _model_file(tmp_path, POMDP), "--json")
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["states"] == 3 and info["actions"] == ["a1", "a2"] and info["transitions"] == 14
    assert info["labels"] == {"Fail": 1, "on_lane": 2}
    assert (info["fully_observable"], info["observation_dim"], info["observation_order"]) == (False, 2, 1)
    assert info["interval"] is False and info["delta"] is None


def test_cli_info_npz(run_cli, tmp_path):
    save_model(model_from_dict(copy.deepcopy(POMDP)), tmp_path / "m.npz")
    proc = run_cli("info", tmp_path / "m.npz", "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["observation_order"] == 1


def test_cli_info_dot(run_cli, tmp_path):
    pytest.importorskip("pctl_varpomdp.model.dot")
    path = _model_file(tmp_path, MDP)
    proc = run_cli("info", path, "--dot")
    assert proc.returncode == 0, proc.stderr
    assert "digraph" in proc.stdout and "s0" in proc.stdout
    proc = run_cli("info", path, "--dot", tmp_path / "g.dot")
    assert proc.returncode == 0, proc.stderr
    assert "digraph" in (tmp_path / "g.dot").read_text() and "states:" in proc.stdout


# -- fuzzing: any edit of a valid file gives a model or a ModelError, never another exception ----------

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-3, 5) | st.floats(allow_nan=True, allow_infinity=True)
    | st.sampled_from(["s0", "s9", "a1", ""]),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.sampled_from(["s0", "s1", "x", "lags"]),
                                                                inner, max_size=3),
    max_leaves=8)


def _locations(obj, prefix=()):
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _locations(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _locations(v, prefix + (i,))


@settings(max_examples=80, deadline=None)  # 3000 examples were run once without a failure
@given(base=st.sampled_from([POMDP, MDP]), data=st.data())
def test_fuzzed_edits_raise_only_model_errors(base, data):
    obj = copy.deepcopy(base)
    for _ in range(data.draw(st.integers(1, 3))):
        where = data.draw(st.sampled_from(list(_locations(obj))))
        value = data.draw(json_values)
        if not where:
            obj = value
            continue
        _set(where, value)(obj)
    try:
        model = model_from_dict(obj)
    except ModelError as err:
        assert err.problems and all(isinstance(p, str) and m for p, m in err.problems)
    else:
        assert model.num_states >= 1
