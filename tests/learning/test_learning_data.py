"""Demonstration loading: formats, action columns, and bad data through the CLI (exit 2, file + row)."""

from __future__ import annotations


import numpy as np
import pytest

from pctl_varpomdp.errors import DataError
from pctl_varpomdp.learning.data import load_demonstrations


def _csv(path, rows):
    path.write_text("\n".join(",".join(map(str, r)) for r in rows) + "\n")
    return str(path)


def _good_rows(n=8, header=True, action=True):
    rng = np.random.default_rng(0)
    rows = [["x", "y", "act"]] if header else []
    for t in range(n):
        row = [f"{v:.3f}" for v in rng.normal(size=2)]
        rows.append(row + (["left" if t % 3 else "right"] if action else []))
    return rows


def test_header_and_named_action_column(tmp_path):
    p = _csv(tmp_path / "a.csv", _good_rows())
    d = load_demonstrations([p], order=1, action_column="act")
    assert d.channels == ("x", "y")
    assert d.series[0].shape == (8, 2)
    assert d.action_names == ("left", "right")
    assert d.actions[0].tolist() == [1, 0, 0, 1, 0, 0, 1, 0]


def test_no_header_integer_actions_by_index(tmp_path):
    rows = [[0.1, 0.2, 2], [0.3, 0.1, 0], [0.5, 0.9, 10], [0.0, 0.4, "02"]]
    p = _csv(tmp_path / "a.csv", rows)
    d = load_demonstrations([p], order=1, action_column=2)
    np.testing.assert_allclose(d.series[0], [[0.1, 0.2], [0.3, 0.1], [0.5, 0.9], [0.0, 0.4]])
    assert d.action_names == ("a0", "a2", "a10")  # numeric order, not lexicographic
    assert d.actions[0].tolist() == [1, 0, 2, 1]


def test_npz_with_parallel_actions(tmp_path):
    path = tmp_path / "d.npz"
    rng = np.random.default_rng(1)
    np.savez(path, s1=rng.normal(size=(5, 3)), s1__actions=np.array(["a", "b", "a", "a", "b"]),
             s2=rng.normal(size=(6, 3)), s2__actions=np.array(["b"] * 6))
    d = load_demonstrations([str(path)], order=1)
    assert d.keys == ("s1", "s2") and d.action_names == ("a", "b")
    assert [s.shape for s in d.series] == [(5, 3), (6, 3)]
    assert d.actions[1].tolist() == [1] * 6


def test_constant_channel_dropped_with_warning(tmp_path):
    rows = [["x", "c", "y"]] + [[t * 0.1, 5.0, (t * 7 % 3) * 0.2] for t in range(6)]
    d = load_demonstrations([_csv(tmp_path / "a.csv", rows)], order=1)
    assert d.channels == ("x", "y") and d.dropped_channels == ("c",)
    assert d.series[0].shape == (6, 2) and "constant" in d.warnings[0]


def _cli_learn(run_cli, paths, *extra, cwd):
    return run_cli("learn", *paths, "--order", "1", "--out", cwd / "m.json", "--quiet", *extra, cwd=cwd, timeout=120)


BAD_CASES = {
    # name: (rows, action column, expected fragments of the message)
    "non_numeric": ([["x", "y"], [0.1, 0.2], [0.3, "abc"], [0.5, 0.1], [0.2, 0.2]], None, ["line 3", "'abc'"]),
    "empty_cell": ([["x", "y"], [0.1, 0.2], [0.3, 0.1], ["", 0.1], [0.2, 0.2]], None, ["line 4", "empty"]),
    "nan": ([["x", "y"], [0.1, 0.2], [0.3, 0.1], [0.5, 0.4], ["nan", 0.2]], None, ["line 5", "nan"]),
    "inf": ([[0.1, 0.2], ["inf", 0.1], [0.5, 0.4], [0.7, 0.2]], None, ["line 2", "inf"]),
    "ragged": ([["x", "y"], [0.1, 0.2], [0.3, 0.1, 0.9], [0.5, 0.4]], None, ["line 3", "3 columns"]),
    "too_few_rows": ([["x", "y"], [0.1, 0.2], [0.3, 0.1]], None, ["2 data rows", "at least 3"]),
    "missing_action_column": ([["x", "y"], [0.1, 0.2], [0.3, 0.1], [0.5, 0.4]], "act", ["line 1", "'act'"]),
    "all_constant": ([["x"], [1.0], [1.0], [1.0], [1.0]], None, ["constant"]),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_data_exits_2_naming_file_and_row(run_cli, tmp_path, case):
    rows, action, fragments = BAD_CASES[case]
    path = _csv(tmp_path / f"{case}.csv", rows)
    with pytest.raises(DataError) as info:  # the library error, in-process
        load_demonstrations([path], order=1, action_column=action)
    for fragment in fragments + [f"{case}.csv"]:
        assert fragment in str(info.value)
    extra = ["--action-column", action] if action else []
    proc = _cli_learn(run_cli, [path], *extra, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert f"{case}.csv" in proc.stderr and fragments[0] in proc.stderr


def test_inconsistent_columns_across_files(run_cli, tmp_path):
    a = _csv(tmp_path / "a.csv", [["x", "y"]] + [[t, t * t % 5] for t in range(5)])
    b = _csv(tmp_path / "b.csv", [["x", "y", "z"]] + [[t, t % 2, t % 3] for t in range(5)])
    proc = _cli_learn(run_cli, [a, b], cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "b.csv, line 2" in proc.stderr and "3 observation columns" in proc.stderr


def test_missing_file_and_bad_label(run_cli, tmp_path):
    proc = _cli_learn(run_cli, [str(tmp_path / "nope.csv")], cwd=tmp_path)
    assert proc.returncode == 2 and "nope.csv" in proc.stderr and "Traceback" not in proc.stderr
    a = _csv(tmp_path / "a.csv", [["x", "y"]] + _good_rows(header=False, action=False))
    proc = _cli_learn(run_cli, [a], "--label", "bad label", cwd=tmp_path)
    assert proc.returncode == 2 and "--label" in proc.stderr


def test_npz_bad_data_through_the_cli(run_cli, tmp_path):
    path = tmp_path / "d.npz"
    good = np.random.default_rng(0).normal(size=(6, 2))
    bad = good.copy()
    bad[3, 1] = np.nan
    np.savez(path, walk=good, broken=bad)
    proc = _cli_learn(run_cli, [str(path)], cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "d.npz:broken, row 4" in proc.stderr
    np.savez(path, walk=good, walk__actions=np.array(["a"] * 5))
    proc = _cli_learn(run_cli, [str(path)], cwd=tmp_path)
    assert proc.returncode == 2 and "5 actions for 6 rows" in proc.stderr
    np.savez(path, walk=good)
    proc = _cli_learn(run_cli, [str(path)], "--action-column", "act", cwd=tmp_path)
    assert proc.returncode == 2 and "walk__actions" in proc.stderr


@pytest.mark.parametrize("sep", ["\t", ";", " ", "   "])
def test_other_separators(tmp_path, sep):
    path = tmp_path / "w.txt"
    path.write_text("\n".join(sep.join(f"{v:.2f}" for v in row) for row in [[0.1, 0.2], [0.3, 0.5], [0.2, 0.9]]))
    d = load_demonstrations([str(path)], order=1)
    np.testing.assert_allclose(d.series[0], [[0.1, 0.2], [0.3, 0.5], [0.2, 0.9]])


from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(t=st.integers(3, 30), n=st.integers(1, 4), header=st.booleans(), seed=st.integers(0, 2**16),
       actions=st.lists(st.sampled_from(["none", "brake", "steer"]), min_size=30, max_size=30))
def test_csv_round_trip(tmp_path, t, n, header, seed, actions):
    values = np.random.default_rng(seed).normal(size=(t, n)) * 10.0 ** np.arange(n)
    values[:, 0] += np.arange(t)  # never constant
    rows = ([[f"c{j}" for j in range(n)] + ["act"]] if header else []) + \
        [[repr(float(v)) for v in row] + [a] for row, a in zip(values, actions)]
    path = tmp_path / f"rt_{seed}_{t}_{n}_{int(header)}.csv"
    d = load_demonstrations([_csv(path, rows)], order=1, action_column="act" if header else n)
    np.testing.assert_array_equal(d.series[0], values)
    assert list(np.asarray(d.action_names)[d.actions[0]]) == actions[:t]
