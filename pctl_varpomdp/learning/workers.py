"""Chains in worker processes that never outlive the fit, and stopping a fit early without losing it.

**Executors.**  An executor runs independent tasks (the sampler's chains, the checker's Monte Carlo
episode batches) somewhere and returns their results in task order: :class:`LocalExecutor` (the
default) in forked processes on this machine, :class:`.dask_chains.DaskExecutor` on a Dask
cluster.  Each task carries its own seed, so the results do not depend on which executor ran it.

**Stop requests.**  While :func:`stop_on_signals` is active (in the main thread), SIGINT (Ctrl-C)
and SIGTERM (a job scheduler, a CI timeout) do not kill the fit: they set a stop request that every
chain reads after each sweep; each chain then returns its best sample so far, the fit completes as
usual with a note, and :attr:`StopRequest.signal_name` says what stopped it.  A second signal
aborts (``KeyboardInterrupt``), killing the workers.  :func:`run_chains` activates it itself when
nobody did; a CLI activates it around its whole command so that a signal during the final
write is deferred too.

**Workers.**  Chains run in forked processes, one per chain, at most ``jobs`` at a time, each
sending its result back through its own pipe.  They cannot outlive the command:

* the parent kills every worker still alive when it leaves :func:`run_chains` for any reason
  (an exception, a second signal, an error in another chain);
* a worker checks its parent's pid after every sweep and exits as soon as the parent is gone,
  so even a SIGKILLed parent leaves no sampler running beyond one sweep;
* the stop request is one int in shared memory (set from a signal handler: no locks), so a
  signal sent to the parent alone stops the workers too.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import traceback
from contextlib import contextmanager
from dataclasses import dataclass
from multiprocessing.connection import wait
from typing import Callable, Iterator, Protocol, Sequence

__all__ = ["StopRequest", "stop_on_signals", "Executor", "LocalExecutor", "run_chains"]

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_active: "StopRequest | None" = None


class StopRequest:
    """A stop request shared with forked workers: 0 = keep going, else the number of the signal
    (or -1 for a programmatic :meth:`request`)."""

    def __init__(self):
        ctx = multiprocessing.get_context("fork") if "fork" in multiprocessing.get_all_start_methods() else None
        self._value = ctx.RawValue("i", 0) if ctx is not None else _Plain()

    @property
    def requested(self) -> bool:
        return self._value.value != 0

    @property
    def signal_name(self) -> str | None:
        v = self._value.value
        if v == 0:
            return None
        return signal.Signals(v).name if v > 0 else "request"

    def request(self, signum: int = -1) -> None:
        if self._value.value == 0:
            self._value.value = int(signum)


class _Plain:
    value = 0


@contextmanager
def stop_on_signals() -> Iterator[StopRequest]:
    """Turn the first SIGINT / SIGTERM into a stop request and a second one into KeyboardInterrupt.

    Nested uses share the outer request.  Outside the main thread (where Python cannot install
    signal handlers) it yields a request that only :meth:`StopRequest.request` sets.
    """
    global _active
    if _active is not None:
        yield _active
        return
    stop = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return

    received = []   # this process's own signals: workers that got the same Ctrl-C set the shared flag too

    def handler(signum, frame):
        received.append(signum)
        if len(received) > 1:
            raise KeyboardInterrupt(f"second {signal.Signals(signum).name}: aborted")
        stop.request(signum)

    previous = {s: signal.signal(s, handler) for s in _SIGNALS}
    _active = stop
    try:
        yield stop
    finally:
        _active = None
        for s, h in previous.items():
            signal.signal(s, h)


def _worker(conn, run: Callable, task, parent: int, stop: StopRequest) -> None:
    """Body of a forked worker: run one chain, send ``("ok", result)`` or ``("error", traceback)``."""
    def on_signal(signum, frame):   # a signal to the whole group: stop like the parent does
        stop.request(signum)

    for s in _SIGNALS:
        signal.signal(s, on_signal)

    def should_stop() -> bool:
        if os.getppid() != parent:     # orphaned: nobody can receive the result
            os._exit(1)
        return stop.requested

    try:
        message = ("ok", run(task, should_stop))
    except BaseException:               # noqa: BLE001 - reported to the parent, which re-raises
        message = ("error", traceback.format_exc())
    if os.getppid() == parent:
        try:
            conn.send(message)
        except (BrokenPipeError, OSError):
            pass
    conn.close()


class Executor(Protocol):
    """Runs ``[run(task, should_stop) for task in tasks]`` and returns the results in task order.

    ``run`` must check ``should_stop()`` regularly (after every sweep) and then return its best
    result so far; the executor makes it true once :func:`stop_on_signals` has a stop request, and
    leaves nothing running when ``map`` returns or raises.  ``slots`` is how many tasks run at once.
    """

    slots: int

    def map(self, run: Callable, tasks: Sequence) -> list: ...


@dataclass(frozen=True)
class LocalExecutor:
    """Up to ``jobs`` forked processes on this machine, one per task; in this process when
    ``jobs <= 1``, for a single task, or where fork is unavailable."""

    jobs: int = 1

    @property
    def slots(self) -> int:
        return max(1, self.jobs)

    def map(self, run: Callable, tasks: Sequence) -> list:
        with stop_on_signals() as stop:
            if self.jobs <= 1 or len(tasks) <= 1 or "fork" not in multiprocessing.get_all_start_methods():
                return [run(task, lambda: stop.requested) for task in tasks]
            return _run_forked(run, list(tasks), self.jobs, stop)


def run_chains(run: Callable, tasks: Sequence, jobs: int = 1, *, executor: Executor | None = None) -> list:
    """``[run(task, should_stop) for task in tasks]`` on ``executor`` (default: ``LocalExecutor(jobs)``)."""
    return (LocalExecutor(jobs) if executor is None else executor).map(run, list(tasks))


def _run_forked(run, tasks, jobs, stop):
    ctx = multiprocessing.get_context("fork")
    parent = os.getpid()
    results: list = [None] * len(tasks)
    running: dict = {}        # receiving connection -> (task index, process)
    started: list = []        # every process, listed before it starts: the finally block kills them all
    pending = list(range(len(tasks)))
    try:
        while pending or running:
            while pending and len(running) < jobs:
                i = pending.pop(0)
                recv, send = ctx.Pipe(duplex=False)
                proc = ctx.Process(target=_worker, args=(send, run, tasks[i], parent, stop), daemon=True,
                                   name=f"chain-{i}")
                started.append((proc, recv))
                proc.start()
                send.close()
                running[recv] = (i, proc)
            for conn in wait(list(running), timeout=1.0):
                i, proc = running[conn]
                try:
                    status, payload = conn.recv()
                except EOFError:
                    proc.join()
                    raise RuntimeError(f"chain {i}: worker process died (exit code {proc.exitcode})") from None
                del running[conn]
                proc.join()
                if status == "error":
                    raise RuntimeError(f"chain {i} failed in its worker process:\n{payload}")
                results[i] = payload
    finally:
        # Also on an interrupt inside recv/join/start: a worker blocked writing its result would
        # otherwise wait for a reader forever.
        for proc, conn in started:
            if proc.is_alive():
                proc.kill()
            if proc.pid is not None:
                proc.join()
            conn.close()
    return results
