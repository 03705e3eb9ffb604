"""What every benchmark shares: BLAS threads pinned before numpy starts, and median timings.

A benchmark (run as ``python benchmarks/bench_x.py``, so this folder is on ``sys.path``) starts with

    from timing import median_time, pin_blas_threads
    THREADS = pin_blas_threads(sys.argv)        # before numpy is imported

``pin_blas_threads`` sets OMP/OPENBLAS/MKL_NUM_THREADS: to ``--threads N`` when the command line has
it, else to 1 where the environment sets nothing, so a figure measures one core unless asked; it
also puts this checkout's package first on ``sys.path``.  This module imports nothing heavy.
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

BLAS_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
ROOT = Path(__file__).resolve().parents[1]


def pin_blas_threads(argv: Sequence[str] = ()) -> int:
    """Pin the BLAS thread pools; the thread count.  Effective only before numpy is imported (BLAS
    reads the variables once): a test importing a benchmark for its helpers changes nothing."""
    argv = list(argv)
    if "--threads" in argv:
        threads = argv[argv.index("--threads") + 1]
        for var in BLAS_THREAD_VARIABLES:
            os.environ[var] = threads
    else:
        for var in BLAS_THREAD_VARIABLES:
            os.environ.setdefault(var, "1")
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    return int(os.environ["OMP_NUM_THREADS"])


@dataclass(frozen=True)
class Timing:
    """Medians over ``runs`` calls: ``wall`` seconds (perf_counter), ``cpu`` seconds of this process
    (process_time, which children's work is not in); ``times`` every wall time; ``result`` the last
    call's return value."""

    wall: float
    cpu: float
    times: tuple[float, ...]
    result: Any

    @property
    def max(self) -> float:
        return max(self.times)


def median_time(fn: Callable[[], Any], runs: int, *, warmup: int = 0) -> Timing:
    """Call ``fn()`` ``warmup`` times untimed, then ``runs`` times timed."""
    if runs < 1:
        raise ValueError(f"runs must be at least 1, got {runs}")
    for _ in range(warmup):
        fn()
    walls, cpus, result = [], [], None
    for _ in range(runs):
        wall, cpu = time.perf_counter(), time.process_time()
        result = fn()
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
    return Timing(statistics.median(walls), statistics.median(cpus), tuple(walls), result)
