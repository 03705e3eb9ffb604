"""What a check interrupted by Ctrl-C (``KeyboardInterrupt``) still returns.

The rule, for ``check`` and ``check_properties`` alike: every property already checked is
returned in full; the running one is returned with the bracket reached so far and
``interrupted=True``; the properties after it are not checked.  Both functions then raise
:class:`CheckInterrupted`, a ``KeyboardInterrupt`` carrying those ``results`` (so code that does
not know it still stops as on Ctrl-C); ``pctl-varpomdp check`` prints them and exits 130.

Engine hook: an engine that tightens its bracket step by step (a horizon ladder, an iteration,
an exploration) calls :func:`offer` with its best *sound* bracket so far of the until
probability it was asked for (the optimum of its own call, at the initial belief, rounded
outward like its final answer).  The checker opens one :func:`operator` frame per P operator,
maps the last offer through the formula's negation, and puts it into the interrupted result.
Without an offer the frame holds the precomputation's bracket (``[b0 . yes, 1 - b0 . no]``,
offered by the checker once the partition is known), or [0, 1].
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from typing import Iterator


@dataclass(eq=False)   # frames are removed by identity: a nested operator's frame may equal its parent's
class _Frame:
    negated: bool
    lower: float = 0.0
    upper: float = 1.0
    note: str = "nothing computed yet: the trivial bracket [0, 1]"


_frames: list[_Frame] = []


class OperatorInterrupted(KeyboardInterrupt):
    """Raised out of one P operator: the bracket of its path formula reached so far."""

    def __init__(self, lower: float, upper: float, note: str):
        super().__init__(note)
        self.lower, self.upper, self.note = lower, upper, note


class ResultReady(KeyboardInterrupt):
    """Raised when a property's result was complete but its extras (e.g. per-initial-state values)
    were not: ``result`` is the result to return, marked interrupted."""

    def __init__(self, result):
        super().__init__("interrupted")
        self.result = result


class CheckInterrupted(KeyboardInterrupt):
    """Ctrl-C during a check: ``results`` holds the finished properties and the interrupted one."""

    def __init__(self, results: list):
        super().__init__(f"interrupted after {len(results)} properties")
        self.results = results


def offer(lower: float, upper: float, note: str) -> None:
    """Record a sound bracket of the until probability being computed (see the module doc).
    Offers outside a check, and offers no tighter than the current one, are ignored."""
    if not _frames:
        return
    f = _frames[-1]
    lower, upper = max(f.lower, float(lower)), min(f.upper, float(upper))
    if lower <= upper and (lower, upper) != (f.lower, f.upper):
        f.lower, f.upper, f.note = lower, upper, note


@contextmanager
def operator(negated: bool) -> Iterator[None]:
    """One P operator: a KeyboardInterrupt inside becomes :class:`OperatorInterrupted` with the
    path formula's bracket so far (the until's, complemented when the path is a negated until)."""
    frame = _Frame(negated)
    _frames.append(frame)
    try:
        yield
    except KeyboardInterrupt:   # also an inner (nested) operator's: this frame's bracket is the one asked for
        lo, hi = (1.0 - frame.upper, 1.0 - frame.lower) if frame.negated else (frame.lower, frame.upper)
        raise OperatorInterrupted(lo, hi, frame.note) from None
    finally:
        _frames.remove(frame)
