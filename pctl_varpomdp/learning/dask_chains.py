"""Chains (or any independent seeded tasks) on a Dask distributed cluster: the ``[dask]`` extra.

:class:`DaskExecutor` is an :class:`.workers.Executor`: ``DaskExecutor(workers=N)`` starts a
local cluster of N single-threaded worker processes for the duration of one ``map`` and closes
it afterwards; ``DaskExecutor(scheduler="tcp://host:8786")`` submits to a running cluster.

Stopping follows :mod:`.workers`: a stop request (the first Ctrl-C or SIGTERM) is forwarded to
the tasks through a ``distributed.Event`` that every task reads after each sweep, so every chain
returns its best sample so far.  The local cluster's workers ignore SIGINT (a Ctrl-C reaches the
whole process group; the parent decides), and the cluster is closed whatever happens, so no
worker outlives the command; on an existing cluster the event is set and the futures cancelled
when ``map`` leaves, so no chain keeps sampling there either.
"""

from __future__ import annotations

import logging
import signal
import socket
import time
import uuid
from contextlib import ExitStack
from dataclasses import dataclass
from typing import Callable, Sequence

from pctl_varpomdp.errors import OptionalDependencyError, PctlVarpomdpError

from .workers import stop_on_signals

_POLL = 0.2   # seconds between looks at the stop request and the futures
_PROBE = 5.0  # seconds a scheduler's TCP port has to accept a connection before it is reported unreachable


def _distributed():
    try:
        import distributed  # optional extra 'dask'
    except ImportError:
        raise OptionalDependencyError("running chains on Dask needs the dask extra: "
                                      "pip install 'pctl_varpomdp[dask]'") from None
    return distributed


def _unreachable(address: str, err: BaseException) -> PctlVarpomdpError:
    return PctlVarpomdpError(f"--scheduler {address!r}: cannot reach a Dask scheduler there ({err}); start one "
                             "(dask scheduler) or check the address")


def _check_reachable(distributed, address: str, seconds: float) -> None:
    """Fail at once when a tcp/tls scheduler address accepts no connection (refused, unknown host, no
    answer within ``seconds``): the client would retry for its whole connect timeout first.  Other
    schemes, and addresses without a port, are left to the client."""
    scheme, location = distributed.comm.addressing.parse_address(address)
    if scheme not in ("tcp", "tls"):
        return
    try:
        host, port = distributed.comm.addressing.parse_host_port(location)
    except ValueError:
        return
    try:
        socket.create_connection((host, port), timeout=seconds).close()
    except OSError as err:
        raise _unreachable(address, err) from None


def _ignore_sigint() -> None:
    """Run in each local worker's main thread: a Ctrl-C to the group is the parent's to handle."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _remote(run: Callable, task, event_name: str):
    """A task on a worker: ``run(task, should_stop)`` with the stop request read from the event."""
    from distributed import Event  # optional extra 'dask'

    event = Event(event_name)
    return run(task, event.is_set)


@dataclass(frozen=True)
class DaskExecutor:
    """Tasks on a Dask cluster: an existing one at ``scheduler`` (an address such as
    ``tcp://10.0.0.5:8786``), else a local cluster of ``workers`` single-threaded processes.
    ``slots`` (= ``workers``) is how many tasks are taken to run at once, for the time budget."""

    scheduler: str | None = None
    workers: int = 2
    connect_timeout: float = 30.0

    def __post_init__(self):
        if self.scheduler is None and self.workers < 1:
            raise ValueError(f"workers={self.workers!r} is invalid: a local cluster needs at least 1 worker")

    @property
    def slots(self) -> int:
        return self.workers

    def map(self, run: Callable, tasks: Sequence) -> list:
        distributed = _distributed()
        tasks = list(tasks)
        with stop_on_signals() as stop, ExitStack() as stack:
            if self.scheduler is None:
                cluster = stack.enter_context(distributed.LocalCluster(
                    n_workers=self.workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                    silence_logs=logging.ERROR))
                client = stack.enter_context(distributed.Client(cluster))
                client.run(_ignore_sigint)
            else:
                _check_reachable(distributed, self.scheduler, min(_PROBE, self.connect_timeout))
                try:
                    client = stack.enter_context(distributed.Client(self.scheduler, timeout=self.connect_timeout))
                except (OSError, TimeoutError) as err:
                    raise _unreachable(self.scheduler, err) from None
            name = f"pctl-varpomdp-stop-{uuid.uuid4().hex}"
            event = distributed.Event(name, client=client)
            futures = [client.submit(_remote, run, task, name, key=f"{name}-task-{i}", pure=False)
                       for i, task in enumerate(tasks)]
            try:
                while not all(f.done() for f in futures):
                    if stop.requested and not event.is_set():
                        event.set()
                    time.sleep(_POLL)
                return client.gather(futures)
            finally:
                # every task stops after its sweep, whatever made us leave (a second signal, an error)
                event.set()
                client.cancel(futures, force=True)
