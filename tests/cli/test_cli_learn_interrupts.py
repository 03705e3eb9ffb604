"""`pctl-varpomdp learn` interrupted: Ctrl-C (SIGINT to the process group) exits 130 and leaves a valid
model with the best sample so far where --out points; SIGTERM to the learn process alone exits 143 the
same way and leaves no worker running; --max-time writes its note into the model; --plot runs one
sampler, --plot-baseline a second one."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from pctl_varpomdp.model.io import load_model
from tests.processes import HAVE_PROC, still_alive, wait_for_children

DATA = sorted(str(p) for p in (Path(__file__).resolve().parents[2] / "specs" / "driving").glob("demo_*.csv"))[:2]
LEARN = ["learn", *DATA, "--order", "1", "--action-column", "action",
         "--out", "model.json", "--segmentation", "seg.json"]


@pytest.mark.skipif(not HAVE_PROC, reason="needs POSIX signals and /proc")
@pytest.mark.parametrize("how, status", [("SIGINT to the group", 130), ("SIGTERM to the process", 143)])
def test_interrupted_learn_writes_the_best_sample_so_far(run_cli, tmp_path, how, status):
    (tmp_path / "model.json").write_text("previous\n")
    proc = run_cli.start(*LEARN, "--iterations", "100000", "--chains", "2", "--max-time", "600", cwd=tmp_path)
    workers = wait_for_children(proc, 2)
    time.sleep(2.0)
    if how.startswith("SIGINT"):
        os.killpg(proc.pid, signal.SIGINT)
    else:
        os.kill(proc.pid, signal.SIGTERM)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == status, err
    assert still_alive(workers) == []
    name = how.split()[0]
    assert f"note: stopped by {name}" in out and "best sample so far" in out
    assert f"stopped by {name}; model.json, seg.json hold the best sample so far" in err
    assert "Traceback" not in err
    model = load_model(tmp_path / "model.json")
    assert model.metadata["stopped_by"] == name
    assert any(f"stopped by {name}" in note for note in model.metadata["notes"])
    assert (tmp_path / "seg.json").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.json", "seg.json"]    # no temporary files


@pytest.mark.skipif(not HAVE_PROC, reason="needs POSIX signals and /proc")
def test_quiet_interrupted_learn_names_the_files_it_wrote(run_cli, tmp_path):
    """With --quiet nothing lists the files, so the stop message names them."""
    proc = run_cli.start(*LEARN, "--iterations", "100000", "--chains", "2", "--max-time", "600", "--quiet",
                         cwd=tmp_path)
    wait_for_children(proc, 2)
    time.sleep(2.0)
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert out == "" and "stopped by SIGINT; model.json, seg.json hold the best sample so far" in err


def test_max_time_is_noted_in_the_model(run_cli, tmp_path):
    proc = run_cli(*LEARN + ["--iterations", "100000", "--chains", "1", "--max-time", "1.5", "--quiet"], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "warning: max_time=1.5 s reached" in proc.stderr
    notes = load_model(tmp_path / "model.json").metadata["notes"]
    assert any("max_time=1.5 s reached" in n for n in notes)


def test_plot_runs_one_sampler_and_the_baseline_only_when_asked(run_cli, tmp_path):
    pytest.importorskip("matplotlib")
    base = LEARN + ["--iterations", "4", "--chains", "1", "--plot", "seg.png"]
    one = run_cli(*base, cwd=tmp_path)
    assert one.returncode == 0, one.stderr
    assert one.stderr.count("chain 0: iteration 4/4") == 1
    assert (tmp_path / "seg.png").read_bytes()[:4] == b"\x89PNG"
    two = run_cli(*base + ["--plot-baseline"], cwd=tmp_path)
    assert two.returncode == 0, two.stderr
    assert two.stderr.count("chain 0: iteration 4/4") == 2
    alone = run_cli(*LEARN + ["--plot-baseline"], cwd=tmp_path)
    assert alone.returncode == 2 and "give --plot FILE.png too" in alone.stderr
