"""Chains on Dask (the dask extra): the same bytes as the local processes, a Ctrl-C to the process group
stops every chain with its best sample and leaves no worker behind, a bad scheduler address is a
clear error.  Skipped without distributed."""

from __future__ import annotations

import os
import signal
import socket
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from pctl_varpomdp.errors import PctlVarpomdpError  # noqa: E402
from pctl_varpomdp.learning.dask_chains import DaskExecutor  # noqa: E402
from pctl_varpomdp.model.io import load_model  # noqa: E402
from tests.processes import HAVE_PROC, children, still_alive, wait_for_children  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
DATA = sorted(str(p) for p in (ROOT / "specs" / "driving").glob("demo_*.csv"))[:2]
LEARN = ["learn", *DATA, "--order", "1", "--action-column", "action",
         "--out", "model.json", "--chains", "3", "--seed", "4", "--quiet"]
ENV = {"PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}     # dask's workers import this checkout


def test_dask_and_local_processes_write_the_same_bytes(run_cli, tmp_path):
    outs = []
    for name, extra in (("local", []), ("dask", ["--workers", "2"])):
        folder = tmp_path / name
        folder.mkdir()
        proc = run_cli(*LEARN, "--iterations", "12", *extra, cwd=folder, env=ENV)
        assert proc.returncode == 0, proc.stderr
        outs.append((folder / "model.json").read_bytes())
    assert outs[0] == outs[1]


def _never_called(task, should_stop):
    raise AssertionError("no task runs without a scheduler")


def test_an_unreachable_scheduler_is_a_clear_error():
    with pytest.raises(PctlVarpomdpError, match="cannot reach a Dask scheduler"):
        DaskExecutor(scheduler="tcp://127.0.0.1:9", connect_timeout=1.0).map(_never_called, [1])


def _double(task, should_stop):
    return 2 * task


def test_a_refused_scheduler_address_fails_before_the_client_waits(monkeypatch):
    """Nothing listens there: the error comes at once, not after the client's connect timeout."""
    import distributed

    with socket.socket() as free:                   # a port nothing listens on
        free.bind(("127.0.0.1", 0))
        port = free.getsockname()[1]
    monkeypatch.setattr(distributed, "Client", lambda *a, **k: pytest.fail("the client waited to connect"))
    with pytest.raises(PctlVarpomdpError, match=f"127.0.0.1:{port}'.*cannot reach a Dask scheduler.*refused"):
        DaskExecutor(scheduler=f"tcp://127.0.0.1:{port}").map(_never_called, [1])


def test_a_running_scheduler_address_runs_the_tasks():
    import distributed

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as c:
        assert DaskExecutor(scheduler=c.scheduler_address).map(_double, [1, 2, 3]) == [2, 4, 6]


def test_bad_dask_options_exit_2(run_cli, tmp_path):
    for extra, message in ((["--workers", "0"], "at least 1 worker"),
                           (["--workers", "2", "--scheduler", "tcp://127.0.0.1:9"], "give one of them")):
        proc = run_cli(*LEARN, *extra, timeout=120, cwd=tmp_path, env=ENV)
        assert proc.returncode == 2 and message in proc.stderr


@pytest.mark.skipif(not HAVE_PROC, reason="needs POSIX signals and /proc")
def test_ctrl_c_on_dask_writes_the_best_sample_and_leaves_no_worker(run_cli, tmp_path):
    proc = run_cli.start(*LEARN[:-1], "--iterations", "100000", "--max-time", "600", "--workers", "2", cwd=tmp_path,
                         env=ENV)
    wait_for_children(proc, 3, seconds=120)        # two worker processes and multiprocessing's tracker
    time.sleep(8.0)                                 # let the chains sample
    workers = children(proc.pid)
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert still_alive(workers) == []
    assert "note: stopped by SIGINT" in out and "Traceback" not in err
    assert load_model(tmp_path / "model.json").metadata["stopped_by"] == "SIGINT"
