"""CSV files saved by Excel: a UTF-8 byte-order mark ("CSV UTF-8") or UTF-16 ("Unicode text") is the
encoding, not part of the first channel's name; other non-UTF-8 bytes are one clear error."""

import codecs

import numpy as np
import pytest

from pctl_varpomdp.errors import DataError
from pctl_varpomdp.learning.data import load_demonstrations
from pctl_varpomdp.learning.segmentation import make_segmentation, write_segmentation


def _text(seed=0, rows=40):
    rng = np.random.default_rng(seed)
    z = (np.arange(rows) >= rows // 2).astype(int)
    y = np.c_[np.where(z, 3.0, 0.0), np.zeros(rows)] + 0.1 * rng.normal(size=(rows, 2))
    return "root.ty,root.tz\n" + "\n".join(f"{a:.4f},{b:.4f}" for a, b in y) + "\n", np.r_[-1, z[1:]]


@pytest.mark.parametrize("bom, encoding", [(codecs.BOM_UTF8, "utf-8"), (codecs.BOM_UTF16_LE, "utf-16-le"),
                                           (b"", "utf-8")])
def test_byte_order_mark_is_not_part_of_the_first_name(tmp_path, bom, encoding):
    path = tmp_path / "excel.csv"
    path.write_bytes(bom + _text()[0].encode(encoding))
    demos = load_demonstrations([str(path)], order=1)
    assert demos.channels == ("root.ty", "root.tz")


def test_non_utf8_bytes_are_a_clear_error(tmp_path):
    path = tmp_path / "latin.csv"
    path.write_bytes("caf\xe9,x\n1,2\n3,4\n".encode("latin-1"))
    with pytest.raises(DataError, match="latin.csv: not UTF-8 text"):
        load_demonstrations([str(path)], order=1)


def test_segment_finds_the_channels_of_an_excel_file(run_cli, tmp_path):
    text, modes = _text()
    plain = tmp_path / "train.csv"
    plain.write_text(text)
    write_segmentation(make_segmentation([modes], [str(plain)], num_modes=2), tmp_path / "seg.json")
    proc = run_cli("learn", plain, "--order", "1", "--out", tmp_path / "m.json",
                   "--given-segmentation", tmp_path / "seg.json", "--quiet", timeout=120)
    assert proc.returncode == 0, proc.stderr
    excel = tmp_path / "excel.csv"
    excel.write_bytes(codecs.BOM_UTF8 + _text(1)[0].encode())
    proc = run_cli("segment", tmp_path / "m.json", excel, "--out", tmp_path / "s.json", timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "; transitions of the model's single action" in proc.stdout     # (a one-action model)
