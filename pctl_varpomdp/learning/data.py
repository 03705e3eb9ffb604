"""Loading demonstration time series (CSV files or one .npz) with precise errors.

CSV format: one series per file, comma-separated (tab-, semicolon- or
whitespace-separated files work too: the separator is taken from the first
non-blank line), one row per time step; an
optional header row (detected: a non-numeric cell in the first row, ignoring an
action column given by index); an optional action column (``action_column`` =
a header name, which needs a header, or a 0-based column index) whose values are
action names or integers; it is excluded from the observations. Blank lines are
skipped. Row numbers in errors are the file's 1-based line numbers (the header
is line 1).

``.npz``: one 2-D array (T, n) (or 1-D (T,)) per series, named by its key; the
actions of series ``NAME`` may be given in a parallel 1-D array ``NAME__actions``.

Bad data raises :class:`DataError` naming file and row: non-numeric cells,
NaN/inf, magnitudes above ``MAX_ABS`` (1e150), too few rows (< order + 2), inconsistent column counts (within a file
or across files), a missing action column, actions given for some series only.
A channel that is constant over all series (it would make covariances
singular) is dropped; :attr:`Demonstrations.dropped_channels` and
:attr:`Demonstrations.warnings` report it.
"""

from __future__ import annotations

import codecs

import csv
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from pctl_varpomdp.errors import DataError

ACTIONS_SUFFIX = "__actions"
MAX_ABS = 1e150   # larger magnitudes overflow when squared (covariances, standardisation)


@dataclass(frozen=True, eq=False)
class Demonstrations:
    """Loaded series: ``series`` tuple of (T_i, n) float arrays; ``actions`` tuple of
    (T_i,) int arrays indexing ``action_names`` (None without an action column);
    ``sources`` the paths as given (``keys`` the npz array names, else None);
    ``channels`` the kept channel names; ``dropped_channels`` removed constant channels;
    ``lines`` (T_i,) the 1-based file line (CSV) or row (npz) of every row, for error messages;
    ``set_aside`` per series the (T_i,) str cells of the columns excluded by name (e.g. annotations);
    ``from_files``: the sources name files (False for in-memory arrays, named ``series[i]``)."""

    series: tuple[np.ndarray, ...]
    actions: tuple[np.ndarray, ...] | None
    action_names: tuple[str, ...]
    sources: tuple[str, ...]
    keys: tuple[str | None, ...]
    channels: tuple[str, ...]
    dropped_channels: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    lines: tuple[np.ndarray, ...] = ()
    set_aside: tuple[dict, ...] = ()
    from_files: bool = True

    @property
    def dim(self) -> int:
        return self.series[0].shape[1]

    @property
    def num_rows(self) -> int:
        return int(sum(s.shape[0] for s in self.series))

    def describe(self, index: int) -> str:
        """Human-readable name of series ``index`` (file, or file:key for npz)."""
        key = self.keys[index]
        return self.sources[index] if key is None else f"{self.sources[index]}:{key}"

    def where(self, index: int, row: int) -> str:
        """``"FILE, line L"`` (CSV) or ``"FILE:KEY, row R"`` (npz) of row ``row`` of series ``index``."""
        word = "line" if self.keys[index] is None else "row"
        number = int(self.lines[index][row]) if self.lines else row + 1
        return f"{self.describe(index)}, {word} {number}"


@dataclass(frozen=True, eq=False)
class _Raw:
    source: str
    key: str | None
    values: np.ndarray           # (T, n) float
    raw_actions: np.ndarray | None  # (T,) str
    lines: np.ndarray            # (T,) 1-based line numbers (or row numbers for npz)
    channels: tuple[str, ...]
    row_word: str                # "line" for CSV, "row" for npz
    set_aside: dict | None = None  # column name -> (T,) str cells, for columns excluded by name


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _where(raw_source: str, key: str | None, word: str, number: int) -> str:
    name = raw_source if key is None else f"{raw_source}:{key}"
    return f"{name}, {word} {number}"


def _delimiter(text: str) -> str | None:
    """Column separator from the first non-blank line: ',', tab, ';', else whitespace (None)."""
    first = next((line for line in text.splitlines() if line.strip()), "")
    for sep in (",", "\t", ";"):
        if sep in first:
            return sep
    return None


def _decode(data: bytes) -> str:
    """UTF-8 text of a data file; a byte-order mark (Excel's "CSV UTF-8", or UTF-16 "Unicode text")
    says the encoding and is not part of the first column name."""
    if data.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        return data.decode("utf-16")
    return data.decode("utf-8-sig")


def _read_csv(path: str, action_column, set_aside: Sequence[str] = ()) -> _Raw:
    try:
        text = _decode(Path(path).read_bytes())
    except FileNotFoundError:
        raise DataError(f"{path}: no such data file") from None
    except OSError as err:
        raise DataError(f"{path}: cannot read data file ({err})") from None
    except UnicodeDecodeError as err:
        raise DataError(f"{path}: not UTF-8 text ({err}); save the CSV as UTF-8") from None
    delimiter = _delimiter(text)
    rows, line_numbers = [], []
    if delimiter is None:  # whitespace-separated columns
        for number, line in enumerate(text.splitlines(), start=1):
            if line.strip():
                rows.append(line.split())
                line_numbers.append(number)
    else:
        reader = csv.reader(io.StringIO(text), delimiter=delimiter)
        try:
            for row in reader:  # C parser; blank lines skipped, line numbers kept
                if any(cell.strip() for cell in row):
                    rows.append(row)
                    line_numbers.append(reader.line_num)
        except csv.Error as err:
            raise DataError(f"{path}, line {reader.line_num}: malformed CSV ({err})") from None
    if not rows:
        raise DataError(f"{path}: the file is empty")
    numbers = np.array(line_numbers, dtype=int)
    widths = np.fromiter((len(r) for r in rows), dtype=int, count=len(rows))
    bad = np.flatnonzero(widths != widths[0])
    if bad.size:
        i = bad[0]
        raise DataError(f"{path}, line {numbers[i]}: {widths[i]} columns, but line {numbers[0]} has "
                        f"{widths[0]}; every row needs the same number of cells")
    width = int(widths[0])
    cells = np.array(rows, dtype=str).reshape(len(rows), width)
    cells = np.char.strip(cells)

    by_name = isinstance(action_column, str) and not action_column.lstrip("-").isdigit()
    if action_column is not None and not by_name:
        index = int(action_column)
        if not -width <= index < width:
            raise DataError(f"{path}: action column index {index} is out of range "
                            f"(the file has {width} columns, indices 0..{width - 1})")
        action_index = index % width
    else:
        action_index = None

    first, first_line = cells[0], int(numbers[0])
    header_candidates = [c for j, c in enumerate(first) if j != action_index]
    has_header = by_name or any(not _is_number(c) for c in header_candidates)
    if has_header:
        header = tuple(first.tolist())
        cells, numbers = cells[1:], numbers[1:]
    else:
        header = tuple(f"column{j}" for j in range(width))
    if by_name:
        if not any(not _is_number(c) for c in first):
            raise DataError(f"{path}, line {first_line}: --action-column {action_column!r} names a header "
                            f"column, but the file has no header row (line {first_line} is all numbers); "
                            f"add a header or pass a 0-based column index (0..{width - 1})")
        if action_column not in header:
            raise DataError(f"{path}, line 1: no action column named {action_column!r} in the header "
                            f"{list(header)}; pass --action-column with one of these names")
        action_index = header.index(action_column)
    if not cells.shape[0]:
        raise DataError(f"{path}: only a header row (line {first_line}), no data rows")
    aside = {}
    for name in set_aside:
        if not has_header or name not in header:
            raise DataError(f"{path}, line 1: no column named {name!r} in the header "
                            f"{list(header) if has_header else '(the file has none)'}")
        aside[name] = header.index(name)
    keep = [j for j in range(width) if j != action_index and j not in aside.values()]
    if not keep:
        raise DataError(f"{path}: no observation columns besides the action column")
    numeric = cells[:, keep]
    try:
        values = numeric.astype(float)
    except ValueError:
        values = None
    if values is None:  # diagnostics only on failure: find the first bad cell
        for i, row in enumerate(numeric):
            for j, cell in enumerate(row.tolist()):
                if not _is_number(cell):
                    what = "an empty cell" if cell == "" else f"non-numeric cell {cell!r}"
                    hint = "observations must be numbers"
                    if not any(_is_number(c) for c in numeric[:, j].tolist()):
                        hint += (f"; if column {header[keep[j]]!r} holds the actions, pass --action-column "
                                 f"{header[keep[j]] if has_header else keep[j]}")
                    raise DataError(f"{path}, line {numbers[i]}: {what} in column {header[keep[j]]!r}; {hint}")
    raw_actions = cells[:, action_index] if action_index is not None else None
    if raw_actions is not None:
        empty = np.flatnonzero(raw_actions == "")
        if empty.size:
            raise DataError(f"{path}, line {numbers[empty[0]]}: empty action cell in column "
                            f"{header[action_index]!r}")
    return _Raw(path, None, values, raw_actions, numbers, tuple(header[j] for j in keep), "line",
                {name: cells[:, j] for name, j in aside.items()})


def _read_npz(path: str) -> list[_Raw]:
    try:
        archive = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise DataError(f"{path}: no such data file") from None
    except (OSError, ValueError) as err:
        raise DataError(f"{path}: not a readable .npz archive ({err})") from None
    with archive:
        arrays = {k: archive[k] for k in archive.files}
    names = [k for k in arrays if not k.endswith(ACTIONS_SUFFIX)]
    if not names:
        raise DataError(f"{path}: the archive holds no series (only {list(arrays)})")
    orphans = [k for k in arrays if k.endswith(ACTIONS_SUFFIX) and k[: -len(ACTIONS_SUFFIX)] not in arrays]
    if orphans:
        raise DataError(f"{path}: action array {orphans[0]!r} has no series "
                        f"{orphans[0][: -len(ACTIONS_SUFFIX)]!r}")
    out = []
    for key in names:
        arr = arrays[key]
        if arr.ndim == 1:
            arr = arr[:, None]
        if arr.ndim != 2 or arr.shape[1] == 0:
            raise DataError(f"{path}:{key}: expected a (T, n) array with n >= 1, got shape {arr.shape}")
        if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
            raise DataError(f"{path}:{key}: observations must be numeric, got dtype {arr.dtype}")
        acts = arrays.get(key + ACTIONS_SUFFIX)
        if acts is not None:
            acts = np.asarray(acts).ravel()
            if acts.shape[0] != arr.shape[0]:
                raise DataError(f"{path}:{key}{ACTIONS_SUFFIX}: {acts.shape[0]} actions for "
                                f"{arr.shape[0]} rows; give one action per row")
            acts = acts.astype(str)
        out.append(_Raw(path, key, arr.astype(float), acts, np.arange(1, arr.shape[0] + 1),
                        tuple(f"column{j}" for j in range(arr.shape[1])), "row"))
    return out


def _action_codes(raws: list[_Raw]) -> tuple[tuple[np.ndarray, ...] | None, tuple[str, ...]]:
    """Integer action codes per series and the sorted action names.

    Integer-valued actions are named ``a<value>`` and sorted numerically; other
    values are used as names, sorted alphabetically.
    """
    given = [r.raw_actions is not None for r in raws]
    if not any(given):
        return None, ()
    if not all(given):
        missing = raws[given.index(False)]
        raise DataError(f"{_where(missing.source, missing.key, missing.row_word, 1)}: this series has no "
                        f"actions but others do; give an action for every row of every series")
    allvals = np.concatenate([r.raw_actions for r in raws])
    uniq = np.unique(allvals)
    if all(u.lstrip("-").isdigit() for u in uniq.tolist()):
        values, inverse = np.unique(allvals.astype(np.int64), return_inverse=True)  # "02" and "2" agree
        names = tuple(f"a{v}" for v in values.tolist())
    else:
        values, inverse = np.unique(allvals, return_inverse=True)
        names = tuple(values.tolist())
    ends = np.cumsum([r.raw_actions.shape[0] for r in raws])[:-1]
    codes = tuple(np.split(inverse.astype(int).ravel(), ends))
    return codes, names


def load_demonstrations(paths: Sequence[str], *, order: int = 1, action_column=None,
                        drop_constant: bool = True, set_aside: Sequence[str] = ()) -> Demonstrations:
    """Load series from CSV and/or .npz files (see module docstring).

    ``order`` is the AR order r (each series needs at least r + 2 rows);
    ``action_column`` is a CSV header name or 0-based column index (None: no actions;
    .npz files carry their actions as ``NAME__actions`` arrays). ``drop_constant=False``
    keeps constant channels (for data scored by an already learned model, where a channel
    that happens to be constant in a few new series is still one of the model's channels).
    ``set_aside``: CSV header names of columns that are not observations (e.g. per-row annotations),
    returned as text in :attr:`Demonstrations.set_aside`.
    """
    if not paths:
        raise DataError("no data files given")
    if order < 0:
        raise DataError(f"order must be >= 0, got {order}")
    raws: list[_Raw] = []
    for path in paths:
        path = str(path)
        if path.lower().endswith(".npz"):
            if set_aside:
                raise DataError(f"{path}: columns by name ({', '.join(set_aside)}) need CSV files with a header")
            raws.extend(_read_npz(path))
        else:
            raws.append(_read_csv(path, action_column, set_aside))
    if action_column is not None:
        for r in raws:
            if r.raw_actions is None:
                raise DataError(f"{r.source}: --action-column was given but this .npz series {r.key!r} has no "
                                f"{r.key}{ACTIONS_SUFFIX} array")
    first = raws[0]
    for r in raws:
        where = _where(r.source, r.key, r.row_word, int(r.lines[0]) if r.lines.size else 1)
        if r.values.shape[1] != first.values.shape[1]:
            raise DataError(f"{where}: {r.values.shape[1]} observation columns, but "
                            f"{_where(first.source, first.key, 'series', 1).split(', ')[0]} has "
                            f"{first.values.shape[1]}; all series need the same channels")
        bad = np.argwhere(~np.isfinite(r.values))
        if bad.size:
            i, j = bad[0]
            raise DataError(f"{_where(r.source, r.key, r.row_word, int(r.lines[i]))}: {r.values[i, j]} in "
                            f"column {r.channels[j]!r}; remove or interpolate missing/infinite values")
        big = np.argwhere(np.abs(r.values) > MAX_ABS)
        if big.size:  # squares would overflow in the covariances
            i, j = big[0]
            raise DataError(f"{_where(r.source, r.key, r.row_word, int(r.lines[i]))}: {r.values[i, j]:g} in "
                            f"column {r.channels[j]!r} is too large (|value| > {MAX_ABS:g}); rescale the channel")
        if r.values.shape[0] < order + 2:
            raise DataError(f"{r.source if r.key is None else r.source + ':' + r.key}: {r.values.shape[0]} data "
                            f"rows, but order {order} needs at least {order + 2} (r conditioning rows + 2)")
    codes, action_names = _action_codes(raws)

    stacked = np.concatenate([r.values for r in raws])
    span = np.ptp(stacked, axis=0)
    constant = span <= 1e-12 * np.maximum(1.0, np.abs(stacked).max(axis=0))
    channels = first.channels
    warnings = []
    if not drop_constant:
        constant = np.zeros_like(constant)
    elif constant.all():
        raise DataError(f"{first.source}: every observation channel is constant over all series (range "
                        f"<= 1e-12 x max(1, |value|)); nothing to learn from")
    dropped = tuple(c for c, k in zip(channels, constant) if k)
    if dropped:
        warnings.append(f"dropped constant channel(s) {list(dropped)} (a constant channel makes the "
                        f"covariances singular); the model observes the other {int((~constant).sum())}")
    keep = ~constant
    return Demonstrations(
        series=tuple(np.ascontiguousarray(r.values[:, keep]) for r in raws),
        actions=codes,
        action_names=action_names,
        sources=tuple(r.source for r in raws),
        keys=tuple(r.key for r in raws),
        channels=tuple(c for c, k in zip(channels, keep) if k),
        dropped_channels=dropped,
        warnings=tuple(warnings),
        lines=tuple(r.lines for r in raws),
        set_aside=tuple(r.set_aside or {} for r in raws),
    )


__all__ = ["Demonstrations", "load_demonstrations", "ACTIONS_SUFFIX"]
