"""``--given-segmentation``: series are matched to the data files by the names the segmentation
file records, not by position; a data file it does not name is an error naming both."""

import shutil

import numpy as np
import pytest

from pctl_varpomdp.errors import DataError
from pctl_varpomdp.learning.data import load_demonstrations
from pctl_varpomdp.learning.pipeline import learn_model
from pctl_varpomdp.learning.segmentation import make_segmentation, write_segmentation


def _files(tmp_path):
    """Two CSV series of equal length with different modes: mode 0 near 0, mode 1 near 5."""
    rng = np.random.default_rng(3)
    paths, modes = [], []
    for name, switch in (("seq5.csv", 20), ("seq4.csv", 45)):
        z = (np.arange(60) >= switch).astype(int)
        y = np.where(z, 5.0, 0.0) + 0.1 * rng.normal(size=60)
        p = tmp_path / name
        p.write_text("x\n" + "\n".join(f"{v:.4f}" for v in y) + "\n")
        paths.append(str(p))
        modes.append(np.r_[-1, z[1:]])
    write_segmentation(make_segmentation(modes, paths, num_modes=2), tmp_path / "seg.json")
    return paths


def _offsets(paths, seg):
    model, _ = learn_model(load_demonstrations(paths, order=1), order=1, given_segmentation=seg)
    return model.observations.offsets[:, 0], model.transitions[0].toarray()


def test_order_of_the_data_files_does_not_matter(tmp_path):
    paths = _files(tmp_path)
    seg = tmp_path / "seg.json"
    a = _offsets(paths, seg)
    b = _offsets(paths[::-1], seg)
    assert np.allclose(a[0], b[0]) and np.allclose(a[1], b[1])
    # and the fit is right: mode 1 sits near 5 (AR(1): offset = mean * (1 - coefficient))
    assert a[1][0, 1] > 0 and a[1][1, 0] == 0.0


def test_same_file_name_from_another_folder_matches(tmp_path):
    paths = _files(tmp_path)
    other = tmp_path / "copy"
    other.mkdir()
    moved = [shutil.copy(p, other) for p in paths]
    assert np.allclose(_offsets(moved, tmp_path / "seg.json")[0], _offsets(paths, tmp_path / "seg.json")[0])


def test_unknown_data_file_is_named_with_the_file_series(run_cli, tmp_path):
    paths = _files(tmp_path)
    third = tmp_path / "seq3.csv"
    shutil.copy(paths[0], third)
    with pytest.raises(DataError, match=r"data series 2 \(.*seq3.csv\) is not in the segmentation file, "
                                        r"whose series are .*seq5.csv, .*seq4.csv"):
        learn_model(load_demonstrations([paths[0], str(third)], order=1), order=1,
                    given_segmentation=tmp_path / "seg.json")
    proc = run_cli("learn", paths[0], third, "--order", "1", "--out", tmp_path / "m.json",
                   "--given-segmentation", tmp_path / "seg.json", "--quiet", timeout=120)
    assert proc.returncode == 2 and "seq3.csv" in proc.stderr and "Traceback" not in proc.stderr


def test_bad_label_with_a_given_segmentation_writes_nothing(run_cli, tmp_path):
    """No sampler ran, so there is nothing to keep: one error naming the segmentation's modes."""
    paths = _files(tmp_path)
    proc = run_cli("learn", *paths, "--order", "1", "--out", tmp_path / "m.json",
                   "--given-segmentation", tmp_path / "seg.json", "--label", "high=5", "--quiet", timeout=120)
    assert proc.returncode == 2 and "seg.json has 2 modes (0..1)" in proc.stderr, proc.stderr
    assert "sampler" not in proc.stderr and "Traceback" not in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["seg.json", "seq4.csv", "seq5.csv"]
