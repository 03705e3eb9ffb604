"""The driving demo's loop: collect the data a projection asks for, recount, check again.

After a check, every ``unknown`` verdict on a learned model carries ``details.data_needed`` (the
smallest multiple of its current transition counts whose projected bracket decides it; see
:mod:`pctl_varpomdp.checking.data_needed`). A round of :func:`collect_until_decided` takes the
largest such multiple that stays within the data budget (so every verdict the projection says that
much data decides gets it), simulates ``(m - 1)`` times as many further demonstrations as the model
has seen from the driving scenario (:func:`pctl_varpomdp.examples.driving.extra_demonstrations`),
writes them as CSV files, segments them with the learned modes and adds their transitions to the counts
(:func:`pctl_varpomdp.learning.more_data.update_from_files`, what ``pctl-varpomdp update`` runs; no
second sampler run), and checks
the properties again on the rebuilt model.

The projection assumes today's frequencies; the new demonstrations have their own, so the next
check is the real test of it. When a verdict is still unknown, the next round projects again from
the larger data set, until nothing the budget allows is left to decide.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence


from pctl_varpomdp.errors import DataError
from pctl_varpomdp.learning.more_data import update_from_files

from . import driving

DEFAULT_MAX_TOTAL = 50      # the most data the demo holds: 50 x the first demonstrations
DEFAULT_MAX_ROUNDS = 3


@dataclass(frozen=True, eq=False)
class MoreDataRound:
    """One round: ``multiple`` of the data the model had (``targets`` the properties whose projection
    asked for at most that), ``demonstrations`` new series, ``transitions`` newly counted mode changes,
    ``total_multiple`` the data now held relative to the first demonstrations, ``model`` the rebuilt
    model and ``results`` its check."""

    multiple: int
    reason: str
    targets: tuple[str, ...]
    demonstrations: int
    transitions: int
    total_multiple: int
    model: object
    results: Sequence


@dataclass(frozen=True, eq=False)
class MoreData:
    """All rounds, and why the loop stopped (``stopped``)."""

    rounds: tuple[MoreDataRound, ...]
    stopped: str

    @property
    def final(self) -> MoreDataRound | None:
        return self.rounds[-1] if self.rounds else None

    def to_json(self) -> dict:
        return {"rounds": [{"multiple": r.multiple, "reason": r.reason, "targets": list(r.targets),
                            "demonstrations": r.demonstrations, "transitions": r.transitions,
                            "total_multiple": r.total_multiple, "properties": [x.to_json() for x in r.results]}
                           for r in self.rounds],
                "stopped": self.stopped}


def choose_multiple(results: Sequence, limit: int) -> tuple[int | None, str, tuple[str, ...]]:
    """The largest finite ``details.data_needed`` <= ``limit`` over unknown verdicts, why, and the names
    of the properties it serves (None and the reason when there is none)."""
    needed = [(r.details.get("data_needed"), r.name or r.formula) for r in results
              if r.error is None and r.verdict == "unknown" and "data_needed" in (r.details or {})]
    finite = [(m, n) for m, n in needed if m is not None]
    within = [(int(m), n) for m, n in finite if m <= limit]
    if within:
        m = max(x for x, _ in within)
        names = tuple(n for _, n in within)
        return m, f"the projection says {m}x the data decides {', '.join(names)}", names
    if finite:
        m = min(x for x, _ in finite)
        return None, f"the smallest projected need, {m}x the data, is beyond the budget (at most {limit}x more)", ()
    if needed:
        return None, "no unknown verdict is projected to be decided by up to 100x the data", ()
    return None, "no unknown verdict left with a data projection", ()


def round_directory(data_dir, batch: int) -> Path:
    """Where round ``batch`` (0-based) writes its demonstrations: ``DATA_DIR/more-data-round<N>``."""
    return Path(data_dir) / f"more-data-round{batch + 1}"


def collect_until_decided(model, results: Sequence, check: Callable[[object], Sequence], *, base_series: int,
                          data_dir, length: int = driving.DEFAULT_LENGTHS[0], seed: int = driving.DEFAULT_SEED,
                          max_total: int = DEFAULT_MAX_TOTAL, max_rounds: int = DEFAULT_MAX_ROUNDS,
                          name: str | None = None) -> MoreData:
    """Rounds of "collect what the projection asks for, recount, ``check``" (see the module doc), starting
    from ``model`` learned on ``base_series`` demonstrations and its ``results``. Each round's
    demonstrations are written as CSV files to :func:`round_directory` and read back by
    :func:`~pctl_varpomdp.learning.more_data.update_from_files`, so ``pctl-varpomdp update MODEL
    DATA_DIR/more-data-round1/*.csv --action-column action`` (and so on per round) reproduces the loop."""
    scenario_actions = driving.default_scenario().actions
    missing = [a for a in scenario_actions if a not in model.actions]
    if missing:
        raise DataError(f"the model has no action {missing[0]!r} of the driving scenario "
                        f"(its actions: {', '.join(model.actions)})")
    rounds: list[MoreDataRound] = []
    total, current, current_results = 1, model, list(results)
    stopped = f"the round limit ({max_rounds}) was reached"
    for batch in range(max_rounds):
        multiple, reason, targets = choose_multiple(current_results, max_total // total)
        if multiple is None:
            stopped = reason
            break
        count = (multiple - 1) * total * int(base_series)
        demos = driving.extra_demonstrations(count, seed=seed, batch=batch, length=length)
        paths = driving.write_demonstrations(demos, round_directory(data_dir, batch), seed=seed, prefix="extra")
        total *= multiple
        rec = update_from_files(current, [str(p) for p in paths], action_column="action",
                                name=name or f"{model.name}x{total}",
                                note=f"{count} simulated demonstrations of {length} rows (driving scenario, "
                                     f"stream SeedSequence({seed}).spawn({batch + 1})[{batch}])")
        current, current_results = rec.model, list(check(rec.model))
        rounds.append(MoreDataRound(multiple=multiple, reason=reason, targets=targets, demonstrations=count,
                                    transitions=int(rec.new_counts.sum()), total_multiple=total, model=current,
                                    results=current_results))
    return MoreData(rounds=tuple(rounds), stopped=stopped)


__all__ = ["MoreData", "MoreDataRound", "choose_multiple", "collect_until_decided", "round_directory",
           "DEFAULT_MAX_TOTAL", "DEFAULT_MAX_ROUNDS"]
