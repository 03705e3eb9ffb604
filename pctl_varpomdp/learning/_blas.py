"""Limit OpenBLAS threads at run time (no threadpoolctl dependency).

The sampler's matrix products are small; multithreaded BLAS on them, with parallel
chains on few cores, is much slower than one thread.  Best effort: a no-op when the
loaded BLAS exposes no thread control.
"""

from __future__ import annotations

import contextlib
import ctypes
import re

_SET = ("openblas_set_num_threads", "scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads")
_GET = ("openblas_get_num_threads", "scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads")


def _controls():
    try:
        with open("/proc/self/maps") as fh:
            paths = sorted(set(re.findall(r"(\S*openblas\S*\.so\S*)", fh.read())))
    except OSError:
        return []
    out = []
    for p in paths:
        try:
            lib = ctypes.CDLL(p)
        except OSError:
            continue
        setter = next((getattr(lib, s) for s in _SET if hasattr(lib, s)), None)
        getter = next((getattr(lib, g) for g in _GET if hasattr(lib, g)), None)
        if setter is not None and getter is not None:
            out.append((setter, getter))
    return out


@contextlib.contextmanager
def blas_threads(n: int):
    """Run the body with at most ``n`` BLAS threads, restoring the previous counts afterwards."""
    ctl = _controls()
    old = [int(g()) for _, g in ctl]
    for s, _ in ctl:
        s(int(n))
    try:
        yield
    finally:
        for (s, _), v in zip(ctl, old):
            s(v)
