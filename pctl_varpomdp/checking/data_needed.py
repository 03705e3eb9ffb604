""""How much more data?": the smallest multiple of a learned model's counts that would decide a verdict.

For an ``unknown`` verdict on a model that records its transition counts
(``metadata.transition_counts``), rebuild the intervals from ``m`` times those counts at the same
empirical frequencies (:func:`pctl_varpomdp.model.counts.scaled_model`) for m on the ladder
2, 5, 10, 20, 50, 100, recompute the bracket's exact sides (robust fully observable and blind values; no
policy simulation, so each step is deterministic) and report the smallest m whose bracket decides the
property. The ladder is searched by bisection (the last multiple first, then halving), about three
checks instead of six: at fixed frequencies more data only narrows the intervals, so a multiple that
decides is followed by deciding ones.

This is a projection, not a guarantee: it assumes the new data reproduce today's frequencies
exactly. Real data move the frequencies (and so the point estimate and the intervals), and the
segmentation the counts come from is taken as given. ``None`` with a note when no multiple up to
the last decides it; the note says whether the point estimate itself (the limit of ever more data
at these frequencies) is decided by the exact bounds -- when it is not, the gap comes from partial
observability (fully observable vs blind bounds), not from the amount of data.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from pctl_varpomdp.errors import DataError
from pctl_varpomdp.model.counts import recorded_counts, scaled_model

DEFAULT_MULTIPLES = (2, 5, 10, 20, 50, 100)
NOT_A_GUARANTEE = ("a projection, not a guarantee: it assumes m times the data at exactly today's transition "
                   "frequencies (same segmentation); new data move the frequencies")

Decide = Callable[[object], tuple]
"""``decide(model) -> (verdict, lower, upper)``: the exact-sides check of the property on ``model``."""


@dataclass(frozen=True)
class DataProjection:
    """``multiple``: the smallest count multiple whose projected bracket decides the property (None: none
    up to the last of the ladder); ``steps``: (multiple, verdict, lower, upper) per multiple probed, in
    increasing order; ``note``."""

    multiple: int | None
    steps: tuple[tuple[int, str | None, float, float], ...]
    note: str

    def details(self) -> dict:
        """The ``details`` entries of a CheckResult."""
        out = {"data_needed": self.multiple,
               "data_needed_projection": [{"multiple": m, "verdict": v, "lower": lo, "upper": hi}
                                          for m, v, lo, hi in self.steps]}
        out["data_needed_note"] = self.note
        return out


def _decided(verdict) -> bool:
    return verdict in ("satisfied", "violated")


def project_data_needed(model, decide: Decide, *, multiples=DEFAULT_MULTIPLES,
                        limit_model=None) -> DataProjection:
    """The first of ``multiples`` at which ``decide(scaled_model(model, m))`` decides (see the module doc).

    ``limit_model`` (optional, e.g. the point estimate without intervals) is checked once when no
    multiple decides, to say whether more data at these frequencies could decide it at all.
    Raises DataError when the model records no transition counts.
    """
    if recorded_counts(model) is None:
        raise DataError(f"{model.name or 'this model'} records no metadata.transition_counts; "
                        "a projection needs the counts behind the intervals")
    ladder = sorted({int(m) for m in multiples})
    if not ladder or ladder[0] < 1:
        raise DataError(f"multiples must be positive integers, got {multiples!r}")
    seen: dict[int, tuple] = {}

    def probe(i: int) -> bool:
        m = ladder[i]
        verdict, lower, upper = decide(scaled_model(model, m))
        seen[m] = (m, verdict, float(lower), float(upper))
        return _decided(verdict)

    def steps() -> tuple:
        return tuple(seen[m] for m in sorted(seen))

    if probe(len(ladder) - 1):
        lo, hi = -1, len(ladder) - 1          # undecided below lo + 1 (at 1x: the caller's verdict), decided at hi
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if probe(mid):
                hi = mid
            else:
                lo = mid
        m, verdict, lower, upper = seen[ladder[hi]]
        return DataProjection(m, steps(), f"{verdict} at {m}x the transition counts, bracket "
                                          f"[{lower:.4g}, {upper:.4g}]; " + NOT_A_GUARANTEE)
    last = seen[ladder[-1]]
    note = f"not decided by {last[0]}x the transition counts (bracket [{last[2]:.4g}, {last[3]:.4g}])"
    if limit_model is not None:
        verdict, lower, upper = decide(limit_model)
        if _decided(verdict):
            note += (f"; the point estimate's exact bounds decide it ([{lower:.4g}, {upper:.4g}]), so still more "
                     "data might")
        else:
            note += (f"; even the point estimate's exact bounds do not decide it ([{lower:.4g}, {upper:.4g}]): the "
                     "gap comes from partial observability (fully observable vs blind bounds), not from the data")
    return DataProjection(None, steps(), note + "; " + NOT_A_GUARANTEE)


__all__ = ["DataProjection", "project_data_needed", "DEFAULT_MULTIPLES", "NOT_A_GUARANTEE"]
