"""Chain workers never outlive the fit: SIGTERM to the fitting process alone, SIGINT to its process
group, or a hard kill of the parent leave no worker running; a stop request returns the best
sample so far (with a note) instead of losing the run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.processes import HAVE_PROC, children, still_alive, wait_for_children

pytestmark = pytest.mark.skipif(not HAVE_PROC, reason="needs POSIX signals and /proc")

ROOT = Path(__file__).resolve().parents[2]

FIT = r"""
import json, sys, warnings
from pctl_varpomdp.learning.bparhmm import BpArHmm
from pctl_varpomdp.learning.data import load_demonstrations
demos = load_demonstrations(sys.argv[1:3], order=1, action_column="action")
warnings.simplefilter("ignore")
fit = BpArHmm(order=1, n_iter=10**6, n_chains=2, n_jobs=2, max_time=None, seed=1).fit(list(demos.series))
print(json.dumps({"stopped_by": fit.stopped_by_, "notes": list(fit.notes_), "modes": fit.num_modes_,
                  "iterations": fit.timings_["iterations"]}))
"""


# Sweeps slowed to three seconds each: the second signal then always lands while the chains are still
# finishing the sweep the first one interrupted (a fast sweep could end the fit between the two signals).
SLOW_FIT = r"""
import time
from pctl_varpomdp.learning import chain
_iterate = chain.iterate
def _slow(*args, **kwargs):
    time.sleep(3.0)
    return _iterate(*args, **kwargs)
chain.iterate = _slow
""" + FIT


def _start(tmp_path, script=FIT, **popen):
    data = sorted(str(p) for p in (ROOT / "specs" / "driving").glob("demo_*.csv"))[:2]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-c", script, *data], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, cwd=tmp_path, **popen)
    workers = wait_for_children(proc, 2)
    time.sleep(1.5)                 # let the chains sample a little
    return proc, workers


@pytest.mark.parametrize("how", ["SIGTERM to the process", "SIGINT to the group"])
def test_signal_stops_workers_and_keeps_the_best_sample(tmp_path, how):
    proc, workers = _start(tmp_path, start_new_session=True)
    if how.startswith("SIGTERM"):
        os.kill(proc.pid, signal.SIGTERM)
    else:
        os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert still_alive(workers) == []
    result = json.loads(out)
    name = "SIGTERM" if how.startswith("SIGTERM") else "SIGINT"
    assert result["stopped_by"] == name
    assert result["notes"] and name in result["notes"][0] and "best sample so far" in result["notes"][0]
    assert result["modes"] >= 1 and 0 < result["iterations"] < 2 * 10**6


def test_workers_exit_when_the_parent_is_killed_hard(tmp_path):
    proc, workers = _start(tmp_path)
    proc.kill()                      # SIGKILL: no handler runs in the parent
    proc.communicate(timeout=30)
    assert still_alive(workers) == []


def test_second_signal_aborts_and_kills_the_workers(tmp_path):
    proc, workers = _start(tmp_path, script=SLOW_FIT)
    os.kill(proc.pid, signal.SIGINT)
    time.sleep(0.2)                  # two signals at once would be delivered as one
    os.kill(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode != 0 and "KeyboardInterrupt" in err
    assert still_alive(workers) == []


def _count_until_stopped(task, should_stop):
    """A stand-in chain: 'sweeps' until asked to stop; task = (sweeps after which to signal, limit)."""
    signal_at, limit = task
    for sweep in range(limit):
        if should_stop():
            return ("stopped", sweep)
        if sweep == signal_at:
            os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.001)
    return ("finished", limit)


def _fail(task, should_stop):
    raise ValueError(f"bad task {task}")


def test_sequential_chains_stop_on_sigint_and_restore_the_handler():
    from pctl_varpomdp.learning.workers import run_chains, stop_on_signals

    before = signal.getsignal(signal.SIGINT)
    with stop_on_signals() as stop:
        out = run_chains(_count_until_stopped, [(5, 10**6), (-1, 10**6)], jobs=1)
    assert stop.signal_name == "SIGINT"
    assert out == [("stopped", 6), ("stopped", 0)]     # the second chain sees the request at once
    assert signal.getsignal(signal.SIGINT) is before
    assert run_chains(_count_until_stopped, [(-1, 3)], jobs=1) == [("finished", 3)]


def test_a_failing_worker_is_reported_with_its_traceback():
    from pctl_varpomdp.learning.workers import run_chains

    with pytest.raises(RuntimeError, match=r"chain [01] failed in its worker process:(.|\n)*ValueError: bad task [ab]"):
        run_chains(_fail, ["a", "b"], jobs=2)
    assert children(os.getpid()) == []
