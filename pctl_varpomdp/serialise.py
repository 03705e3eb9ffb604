"""Neutral serialisation helpers shared by results, models and the CLI.

``json_safe`` turns numpy values into plain JSON values; ``check_writable`` and
``write_text`` let a command fail before a long computation, not after it,
when an output path cannot be written, and turn an ``OSError`` into one clear
message naming the option.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from pctl_varpomdp._atomic import atomic_write_text, is_special
from pctl_varpomdp.errors import PctlVarpomdpError


def json_safe(value: Any) -> Any:
    """Plain JSON value: numpy scalars/arrays converted, NaN/inf -> None, tuples -> lists."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else None
    if isinstance(value, np.ndarray):
        return [json_safe(v) for v in value.tolist()]
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if value is None or isinstance(value, str):
        return value
    return str(value)


def check_writable(path, option: str) -> None:
    """Raise one message naming ``option`` when ``path`` cannot be written (None: nothing to check)."""
    if path is None:
        return
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise PctlVarpomdpError(f"{option} {str(path)!r} is a directory; give a file name such as "
                                f"{str(target / 'out')!r}")
    if not parent.is_dir():
        raise PctlVarpomdpError(f"{option} {str(path)!r}: directory {str(parent)!r} does not exist; create it first")
    if is_special(target):    # a device or FIFO is written into, not replaced: its own permission counts
        if not os.access(target, os.W_OK):
            raise PctlVarpomdpError(f"{option} {str(path)!r} is not writable")
        return
    if not os.access(parent, os.W_OK):
        raise PctlVarpomdpError(f"{option} {str(path)!r}: directory {str(parent)!r} is not writable")


def write_text(path, text: str, option: str) -> None:
    """Write a text output file named by ``option`` (newline-terminated) atomically
    (:mod:`pctl_varpomdp._atomic`); an OSError becomes one message."""
    try:
        atomic_write_text(path, text if text.endswith("\n") else text + "\n")
    except OSError as err:
        raise PctlVarpomdpError(f"{option}: cannot write {path}: {err.strerror or err}") from None
