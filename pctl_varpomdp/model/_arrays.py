"""Conversion of JSON values (nested lists) to numpy arrays, with diagnostics.

The fast path is one ``np.asarray`` call; only when it fails (ragged lists,
strings, null, booleans, wrong nesting) a Python walk finds the first
offending element, so that the message can name its exact JSON path.
"""

from __future__ import annotations

import numpy as np

from ._checks import Problems, index_path, json_repr, json_type


def shape_text(shape: tuple) -> str:
    return "×".join("?" if d is None else str(d) for d in shape) if shape else "scalar"


def to_array(value: object, path: str, problems: Problems, shape: tuple, *,
             integer: bool = False, what: str = "number") -> np.ndarray | None:
    """Convert ``value`` to a float64 (or int64) array of the given shape.

    ``shape`` entries may be None (any length).  Records one problem and
    returns None when the value is not such an array.
    """
    ndim = len(shape)
    if ndim and not isinstance(value, list):
        problems.add(path, f"expected an array of {_describe(shape, what)}, got {json_type(value)}")
        return None
    if any(d == 0 for d in shape) and _is_empty_nest(value):
        return np.zeros(tuple(0 if d is None else d for d in shape), dtype=np.int64 if integer else float)
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError):  # ragged nesting
        arr = None
    if arr is None or arr.dtype.kind not in ("iu" if integer else "iuf") or arr.ndim != ndim:
        if not _diagnose(value, path, problems, shape, integer, what):
            problems.add(path, f"expected {_describe(shape, what)}")
        return None
    expected = tuple(arr.shape[i] if d is None else d for i, d in enumerate(shape))
    if arr.shape != expected:
        problems.add(path, f"wrong shape: expected {shape_text(shape)}, got {shape_text(arr.shape)}")
        return None
    return arr.astype(np.int64 if integer else float, copy=False)


def _describe(shape: tuple, what: str) -> str:
    if len(shape) == 1:
        n = "" if shape[0] is None else f"{shape[0]} "
        return f"{n}{_plural(what)}"
    if len(shape) == 2:
        return f"a {shape_text(shape)} matrix of {_plural(what)}"
    return f"a {shape_text(shape)} array of {_plural(what)}"


def _plural(word: str) -> str:
    if word.endswith("index"):
        return word[:-5] + "indices"
    if word.endswith("y"):
        return word[:-1] + "ies"
    return word + "s"


def _is_empty_nest(value: object) -> bool:
    return isinstance(value, list) and (not value or all(_is_empty_nest(v) for v in value))


def _diagnose(value: object, path: str, problems: Problems, shape: tuple, integer: bool, what: str) -> bool:
    """Walk ``value`` and report its first structural problem; True if one was found."""
    stack = [(value, (), 0)]
    while stack:
        node, index, depth = stack.pop()
        here = index_path(path, index)
        if depth == len(shape):
            if isinstance(node, bool) or not isinstance(node, (int, float)):
                problems.add(here, f"expected a{'n integer' if integer else ' number'}, got {json_repr(node)}")
                return True
            if integer and isinstance(node, float):
                problems.add(here, f"expected an integer {what}, got {json_repr(node)}")
                return True
            if isinstance(node, int) and abs(node) >= 2**63:
                # `:.3g` would overflow on a 400-digit JSON integer
                problems.add(here, f"{what} {_short_int(node)} is out of range")
                return True
            continue
        if not isinstance(node, list):
            problems.add(here, f"expected an array ({shape_text(shape[depth:])}), got {json_repr(node)}")
            return True
        expected = shape[depth]
        if expected is not None and len(node) != expected:
            problems.add(here, f"expected {_entries(expected)}, got {len(node)}")
            return True
        if node and depth + 1 < len(shape) and shape[depth + 1] is None:
            lengths = {len(v) for v in node if isinstance(v, list)}
            if len(lengths) > 1:
                first = len(node[0]) if isinstance(node[0], list) else None
                for i, v in enumerate(node):
                    if isinstance(v, list) and len(v) != first:
                        problems.add(index_path(path, index + (i,)),
                                     f"expected {_entries(first)} like the first row, got {len(v)}")
                        return True
        for i in range(len(node) - 1, -1, -1):
            stack.append((node[i], index + (i,), depth + 1))
    return False


def _short_int(n: int) -> str:
    digits = str(abs(n))
    return str(n) if len(digits) <= 12 else f"{'-' if n < 0 else ''}{digits[0]}.{digits[1:3]}e+{len(digits) - 1}"


def _entries(n: int) -> str:
    return f"{n} entry" if n == 1 else f"{n} entries"
