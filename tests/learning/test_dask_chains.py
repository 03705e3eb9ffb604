"""Chains on Dask (the dask extra): the same bytes as the local processes, a Ctrl-C to the process group
stops every chain with its best sample and leaves no worker behind, a bad scheduler address is a
clear error.  Skipped without distributed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from pctl_varpomdp.errors import PctlVarpomdpError  # noqa: E402
from pctl_varpomdp.learning.dask_chains import DaskExecutor  # noqa: E402
from pctl_varpomdp.learning.workers import LocalExecutor, stop_on_signals  # noqa: E402
from pctl_varpomdp.model.io import load_model  # noqa: E402
from tests.processes import HAVE_PROC, children, still_alive, wait_for_children  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
DATA = sorted(str(p) for p in (ROOT / "specs" / "driving").glob("demo_*.csv"))[:2]
LEARN = [sys.executable, "-m", "pctl_varpomdp.cli", "learn", *DATA, "--order", "1", "--action-column", "action",
         "--out", "model.json", "--chains", "3", "--seed", "4", "--quiet"]
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}


def test_dask_and_local_processes_write_the_same_bytes(tmp_path):
    outs = []
    for name, extra in (("local", []), ("dask", ["--workers", "2"])):
        folder = tmp_path / name
        folder.mkdir()
        proc = subprocess.run(LEARN + ["--iterations", "12", *extra], capture_output=True, text=True, timeout=300,
                              cwd=folder, env=ENV)
        assert proc.returncode == 0, proc.stderr
        outs.append((folder / "model.json").read_bytes())
    assert outs[0] == outs[1]


def _count_until_stopped(task, should_stop):
    sweeps = 0
    while not should_stop() and sweeps < task:
        time.sleep(0.05)
        sweeps += 1
    return sweeps


def test_a_stop_request_reaches_the_tasks_on_the_cluster():
    with stop_on_signals() as stop:
        threading.Timer(10.0, stop.request).start()    # after the cluster is up and the tasks run
        out = DaskExecutor(workers=2).map(_count_until_stopped, [10**6, 3])
    assert out[1] == 3 and out[0] < 10**6      # the long task stopped (it would run for 14 hours)
    assert LocalExecutor(1).map(_count_until_stopped, [3]) == [3]


def test_an_unreachable_scheduler_is_a_clear_error():
    with pytest.raises(PctlVarpomdpError, match="cannot reach a Dask scheduler"):
        DaskExecutor(scheduler="tcp://127.0.0.1:9", connect_timeout=1.0).map(_count_until_stopped, [1])


def test_bad_dask_options_exit_2(tmp_path):
    for extra, message in ((["--workers", "0"], "at least 1 worker"),
                           (["--workers", "2", "--scheduler", "tcp://127.0.0.1:9"], "give one of them")):
        proc = subprocess.run(LEARN + extra, capture_output=True, text=True, timeout=120, cwd=tmp_path, env=ENV)
        assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.skipif(not HAVE_PROC, reason="needs POSIX signals and /proc")
def test_ctrl_c_on_dask_writes_the_best_sample_and_leaves_no_worker(tmp_path):
    proc = subprocess.Popen(LEARN[:-1] + ["--iterations", "100000", "--max-time", "600", "--workers", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=ENV,
                            start_new_session=True)
    wait_for_children(proc, 3, seconds=120)        # two worker processes and multiprocessing's tracker
    time.sleep(8.0)                                 # let the chains sample
    workers = children(proc.pid)
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert still_alive(workers) == []
    assert "note: stopped by SIGINT" in out and "Traceback" not in err
    assert load_model(tmp_path / "model.json").metadata["stopped_by"] == "SIGINT"
