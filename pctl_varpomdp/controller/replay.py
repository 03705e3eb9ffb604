"""Replay recorded observations through a controller and write the action and belief of every step.

``replay`` is runtime-only (numpy): row 0.. of a VAR recording start with the r rows of the initial
history h0, then one observation per action; a discrete recording starts with the initial
observation z0 (a fully observable one with the initial state), then one per action.  The replay
stops at the controller's horizon (a memoryless one has none) or at the end of the data.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from pctl_varpomdp.controller.format import ControllerError
from pctl_varpomdp.controller.runtime import Controller
from pctl_varpomdp.errors import DataError


@dataclass(frozen=True)
class Step:
    """Step ``step``: the belief when acting (S,) and the action chosen; ``observation`` the one that
    followed it (None after the data ended)."""

    step: int
    action: str
    belief: np.ndarray
    observation: object = None


def replay(controller: Controller, observations: Sequence) -> tuple[list[Step], np.ndarray]:
    """Run ``controller`` on a recording; returns the steps and the belief after the last observation."""
    spec = controller.spec
    if spec.kind == "var":
        data = np.asarray(observations, dtype=float)
        r, n = spec.initial_history.shape[0], spec.offsets.shape[1]
        if data.ndim == 2 and data.shape[1] != n:
            raise ControllerError(f"replay: the data have {data.shape[1]} observation columns, the controller "
                                  f"{n}; leave other columns out (run --action-column NAME)")
        if data.ndim != 2 or data.shape[0] < r + 1:
            raise ControllerError(f"replay: need at least {r + 1} rows of {spec.offsets.shape[1]} observations "
                                  f"({r} of initial history, then one per step), got shape {data.shape}")
        controller.reset(history=data[:r])
        rest = list(data[r:])
    else:
        if len(observations) < 2:
            raise ControllerError("replay: need the initial observation and at least one more")
        controller.reset(observation=observations[0])
        rest = list(observations[1:])
    steps = []
    for i, obs in enumerate(rest if controller.steps_left is None else rest[:spec.horizon]):
        belief = controller.belief
        action = controller.act()
        controller.observe(obs)
        steps.append(Step(i, action, belief, obs))
    return steps, controller.belief


def read_names(path, column: str) -> list[str]:
    """One name per row of a CSV file: the column headed ``column``, or the only column (header optional)."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(fh) if r]
    except (OSError, UnicodeDecodeError) as err:
        raise DataError(f"{path}: cannot read it ({getattr(err, 'strerror', None) or err})") from None
    header = [h.strip() for h in rows[0]] if rows else []
    if column not in header and len(header) != 1:
        raise DataError(f"{path}: no column named {column!r}; give one {column} name per row")
    col = header.index(column) if column in header else 0
    return [r[col].strip() for r in rows[1 if column in header else 0:]]


def steps_csv(steps: list[Step], final: np.ndarray, states: Sequence[str]) -> str:
    """CSV text: ``step,action,<one belief column per state>``; a last row (empty action) with the
    belief after the last observation."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["step", "action", *states])
    for s in steps:
        w.writerow([s.step, s.action, *(f"{p:.12g}" for p in s.belief)])
    w.writerow([len(steps), "", *(f"{p:.12g}" for p in final)])
    return out.getvalue()


def steps_json(steps: list[Step], final: np.ndarray, states: Sequence[str], source: str) -> str:
    """JSON text: ``{"controller", "states", "steps": [{"step", "action", "belief"}], "final_belief"}``."""
    doc = {"controller": source, "states": list(states),
           "steps": [{"step": s.step, "action": s.action, "belief": [float(p) for p in s.belief]} for s in steps],
           "final_belief": [float(p) for p in final]}
    return json.dumps(doc, indent=1, allow_nan=False)


__all__ = ["Step", "replay", "read_names", "steps_csv", "steps_json"]
