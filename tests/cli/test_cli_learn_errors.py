"""`learn` on bad input: exit 2, one message naming the file (and line), no traceback (subprocess)."""

from __future__ import annotations


import numpy as np
import pytest

from pctl_varpomdp.errors import DataError
from pctl_varpomdp.learning.data import load_demonstrations
from pctl_varpomdp.learning.segmentation import make_segmentation, write_segmentation


def _good(path, header=True):
    rng = np.random.default_rng(0)
    lines = (["x,y"] if header else []) + [f"{a:.3f},{b:.3f}" for a, b in rng.normal(size=(12, 2))]
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def _learn(run_cli, tmp_path, *args):
    return run_cli("learn", *args, "--quiet", cwd=tmp_path, timeout=120)


# options rejected before any data is read or any sampling starts (one subprocess each)
OPTION_CASES = {
    "max_time_nan": (["--max-time", "nan"], "--max-time must be a positive number"),
    "seed_negative": (["--seed", "-1"], "--seed must be >= 0"),
    "order_0_ar": (["--order", "0"], "--order 0 has no lags"),
    "order_negative": (["--order", "-2"], "--order must be >= 0"),
    "iterations_0": (["--iterations", "0"], "--iterations must be >= 1"),
    "init_features_0": (["--init-features", "0"], "--init-features must be >= 1"),
    "segmentation_dir_missing": (["--segmentation", "nodir/seg.json"], "directory 'nodir' does not exist"),
    "out_is_directory": (["--out", "sub.json"], "is a directory"),
    "label_syntax": (["--label", "safe:0"], "expected NAME=MODE"),
    "label_init": (["--label", "init=0"], "reserved label name: \"init\" is built in"),
    "label_true": (["--label", "true=0"], "reserved label name: \"true\" is a PCTL constant"),
    "label_deadlock": (["--label", "deadlock=0"], "reserved label name: \"deadlock\" is Storm's label"),
}


@pytest.mark.parametrize("case", sorted(OPTION_CASES))
def test_bad_options_exit_2_before_sampling(run_cli, tmp_path, case):
    extra, fragment = OPTION_CASES[case]
    (tmp_path / "sub.json").mkdir()
    data = _good(tmp_path / "a.csv")
    args = [data, "--order", "1", "--out", "m.json", *extra]
    proc = _learn(run_cli, tmp_path, *args)
    assert proc.returncode == 2 and fragment in proc.stderr, proc.stderr
    assert proc.stderr.count("error:") == 1 and not (tmp_path / "m.json").exists()


def test_bad_files_name_file_and_line(tmp_path):
    """Library errors (in-process, fast) for files the CLI reads the same way."""
    def err(paths, **kw):
        with pytest.raises(DataError) as info:
            load_demonstrations([str(p) for p in paths], order=1, **kw)
        return str(info.value)

    header = tmp_path / "header.csv"
    header.write_text("x,y\n\n")
    assert err([header]) == f"{header}: only a header row (line 1), no data rows"
    plain = _good(tmp_path / "plain.csv", header=False)
    msg = err([plain], action_column="act")
    assert msg.startswith(f"{plain}, line 1:") and "no header row" in msg and "0-based column index" in msg
    huge = tmp_path / "huge.csv"
    huge.write_text("1,2\n3,4\n5,1e300\n6,7\n")
    assert err([huge]).startswith(f"{huge}, line 3: 1e+300 in column 'column1' is too large")
    npz = tmp_path / "d.npz"
    np.savez(npz, cube=np.zeros((4, 3, 2)))
    assert "d.npz:cube: expected a (T, n) array" in err([npz])
    np.savez(npz, empty=np.zeros((5, 0)))
    assert "d.npz:empty: expected a (T, n) array with n >= 1, got shape (5, 0)" in err([npz])
    folder = tmp_path / "folder"
    folder.mkdir()
    assert err([folder]).startswith(f"{folder}: cannot read data file")


def test_unwritable_segmentation_is_a_data_error(tmp_path):
    seg = make_segmentation([np.array([-1, 0, 0])], ["a.csv"], [None], num_modes=1)
    with pytest.raises(DataError, match="cannot write the segmentation file"):
        write_segmentation(seg, tmp_path / "missing" / "seg.json")
