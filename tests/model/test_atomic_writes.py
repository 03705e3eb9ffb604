"""Atomic writes: a write that fails or is interrupted halfway leaves the previous file intact and no
temporary file behind (models as JSON and npz, segmentations, plots, text outputs)."""

from __future__ import annotations

import json
import os
import stat
import threading

import numpy as np
import pytest

from pctl_varpomdp._atomic import atomic_open, atomic_write_text
from pctl_varpomdp.errors import ModelError
from pctl_varpomdp.model import io as model_io
from pctl_varpomdp.model.io import load_model, save_model

PAPER = os.path.join(os.path.dirname(__file__), "..", "..", "specs", "paper-example-3d.json")


class Boom(RuntimeError):
    pass


def _half_then_raise(fh, text, exc=Boom):
    fh.write(text[: len(text) // 2])
    fh.flush()
    raise exc("serializer failed halfway")


def _listing(folder):
    return sorted(os.listdir(folder))


@pytest.mark.parametrize("exc", [Boom, KeyboardInterrupt])
def test_failed_write_keeps_previous_file_and_leaves_no_temporary(tmp_path, exc):
    target = tmp_path / "out.json"
    target.write_text('{"old": true}\n')
    with pytest.raises(exc):
        with atomic_open(target) as fh:
            _half_then_raise(fh, '{"new": "a much longer replacement text"}\n', exc)
    assert target.read_text() == '{"old": true}\n'
    assert _listing(tmp_path) == ["out.json"]


def test_failed_first_write_creates_nothing(tmp_path):
    with pytest.raises(Boom):
        with atomic_open(tmp_path / "new.bin", "wb") as fh:
            fh.write(b"partial")
            raise Boom()
    assert _listing(tmp_path) == []


def test_success_replaces_content_keeps_mode_and_writes_through_symlinks(tmp_path):
    real = tmp_path / "real.txt"
    real.write_text("old")
    os.chmod(real, 0o640)
    link = tmp_path / "link.txt"
    link.symlink_to(real)
    atomic_write_text(link, "new")
    assert link.is_symlink() and real.read_text() == "new"
    assert stat.S_IMODE(real.stat().st_mode) == 0o640
    assert _listing(tmp_path) == ["link.txt", "real.txt"]


def test_new_file_gets_the_usual_permissions(tmp_path):
    umask = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "f.txt", "x")
    finally:
        os.umask(umask)
    assert stat.S_IMODE((tmp_path / "f.txt").stat().st_mode) == 0o644


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_interrupted_save_model_keeps_the_previous_model(tmp_path, monkeypatch, suffix):
    model = load_model(PAPER)
    target = tmp_path / f"model{suffix}"
    save_model(model, target)
    before = target.read_bytes()

    if suffix == ".json":
        real_write = model_io.write

        def failing_write(obj, emit):
            real_write(obj, lambda chunk: None)        # serialise fully, emit nothing yet
            emit('{"format": "var-pomdp/1", "states": [')
            raise KeyboardInterrupt

        monkeypatch.setattr(model_io, "write", failing_write)
    else:
        def failing_npz(model, fh, compress=False):
            fh.write(b"PK\x03\x04 truncated archive")
            raise KeyboardInterrupt

        monkeypatch.setattr(model_io, "save_npz", failing_npz)
    with pytest.raises(KeyboardInterrupt):
        save_model(model, target)
    assert target.read_bytes() == before
    assert _listing(tmp_path) == [target.name]
    again = load_model(target)
    assert again.states == model.states


def test_unwritable_folder_is_one_model_error(tmp_path):
    with pytest.raises(ModelError, match="cannot write file"):
        save_model(load_model(PAPER), tmp_path / "missing" / "m.json")


def test_failed_segmentation_and_plot_writes_keep_previous_files(tmp_path, monkeypatch):
    from pctl_varpomdp.learning import segmentation as segfile

    seg = segfile.make_segmentation([np.array([-1, 0, 1, 1])], ["a.csv"])
    path = tmp_path / "seg.json"
    segfile.write_segmentation(seg, path)
    before = path.read_text()
    monkeypatch.setattr(segfile.json, "dumps", lambda *a, **k: (_ for _ in ()).throw(KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):
        segfile.write_segmentation(seg, path)
    assert path.read_text() == before

    pytest.importorskip("matplotlib")
    from pctl_varpomdp import plotting

    png = tmp_path / "plot.png"
    png.write_bytes(b"old png")

    class HalfFigure:
        def savefig(self, fh, format):
            fh.write(b"\x89PNG half")
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        plotting._save(HalfFigure(), png)
    assert png.read_bytes() == b"old png"
    assert _listing(tmp_path) == ["plot.png", "seg.json"]


def _never_replace(monkeypatch):
    """Make any rename by the atomic writer fail the test (and never touch a device node)."""
    from pctl_varpomdp import _atomic

    def refuse(src, dst):
        raise AssertionError(f"atomic writer renamed over {dst}")

    monkeypatch.setattr(_atomic.os, "replace", refuse)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def _fifo_with_a_reader(path):
    """A FIFO at ``path`` and a started thread reading it whole: (the list it appends to, the thread)."""
    os.mkfifo(path)
    got: list[str] = []
    reader = threading.Thread(target=lambda: got.append(open(path).read()), daemon=True)
    reader.start()
    return got, reader


def test_fifo_target_is_written_into_not_replaced(tmp_path, monkeypatch):
    _never_replace(monkeypatch)
    fifo = tmp_path / "pipe"
    got, reader = _fifo_with_a_reader(fifo)
    atomic_write_text(fifo, '{"new": 1}\n')
    reader.join(10)
    assert got == ['{"new": 1}\n'] and stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert _listing(tmp_path) == ["pipe"]


@pytest.mark.skipif(not os.path.exists("/dev/null"), reason="needs /dev/null")
def test_device_target_is_written_into_not_replaced(monkeypatch):
    _never_replace(monkeypatch)
    with atomic_open("/dev/null", "wb") as fh:
        fh.write(b"discarded")
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def _segment_to(run_cli, tmp_path, out: str):
    """``segment`` of 20 random rows under the paper's example model, written to ``out``."""
    csv = tmp_path / "seq.csv"
    rng = np.random.default_rng(0)
    csv.write_text("a,b\n" + "\n".join(f"{x:.3f},{y:.3f}" for x, y in rng.normal(size=(20, 2))) + "\n")
    model = os.path.join(os.path.dirname(__file__), "..", "..", "specs", "paper-example.json")
    return run_cli("segment", model, csv, "--out", out, "--quiet", timeout=120)


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_full_device_is_an_error_not_a_success(run_cli, tmp_path):
    """``segment --out /dev/full``: the write fails, exit 2, and the device stays a device."""
    proc = _segment_to(run_cli, tmp_path, "/dev/full")
    assert proc.returncode == 2 and "No space left" in proc.stderr and "wrote" not in proc.stdout
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)


@pytest.mark.skipif(not os.path.exists("/dev/stdout"), reason="needs /dev/stdout")
def test_dev_stdout_into_a_pipe(run_cli, tmp_path):
    """``--out /dev/stdout`` with stdout a pipe: the symlink leads to a pipe with no path of its own,
    so the file is written through the link."""
    proc = _segment_to(run_cli, tmp_path, "/dev/stdout")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["num_modes"] == 3


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_symlink_to_a_fifo_is_written_through(tmp_path, monkeypatch):
    _never_replace(monkeypatch)
    fifo = tmp_path / "pipe"
    got, reader = _fifo_with_a_reader(fifo)
    link = tmp_path / "link"
    link.symlink_to(fifo)
    atomic_write_text(link, "through\n")
    reader.join(10)
    assert got == ["through\n"] and link.is_symlink() and stat.S_ISFIFO(os.stat(fifo).st_mode)
