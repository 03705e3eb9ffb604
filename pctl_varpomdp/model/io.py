"""Reading, writing and validating VAR-POMDP model files (DESIGN §7).

Two formats with the same content, chosen by file suffix:

* ``.json`` — ``"format": "var-pomdp/1"``, human-readable (see the README's
  model-format section and :mod:`._json`);
* ``.npz`` — arrays plus a JSON header, for large models (see :mod:`._npz`).

Every problem found in a model is collected and raised together as one
:class:`~pctl_varpomdp.errors.ModelError` whose ``problems`` are
``(json_path, message)`` pairs, e.g.
``("transitions.a1[2]", "row sums to 0.93, expected 1 within 1e-09 (state s2)")``.
"""

from __future__ import annotations

import os
from pathlib import Path

from .._atomic import atomic_open
from ..errors import ModelError
from .varpomdp import VarPomdp
from ._checks import Problems
from ._json import FORMAT, from_dict, loads, may_hold_booleans, to_dict, write
from ._npz import load_npz, save_npz
from ._parts import check_parts, parts_of

__all__ = ["FORMAT", "load_model", "save_model", "model_from_dict", "model_to_dict", "validate_model"]

SUFFIXES = (".json", ".npz")


def load_model(path: str | os.PathLike) -> VarPomdp:
    """Read and validate a model file (``.json`` or ``.npz``).

    Raises ModelError naming the file and every problem found in it.
    """
    source = str(path)
    path = Path(path)
    suffix = _suffix(path, source)
    if not path.exists():
        raise ModelError([("", "file not found")], source=source)
    if path.is_dir():
        raise ModelError([("", "is a directory, expected a model file")], source=source)
    if suffix == ".npz":
        return load_npz(path, source)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ModelError([("", "not a UTF-8 text file (expected a JSON model)")], source=source) from None
    except OSError as err:
        raise ModelError([("", f"cannot read file: {err.strerror or err}")], source=source) from None
    return from_dict(loads(text, source), source=source, booleans=may_hold_booleans(text))


def save_model(model: VarPomdp, path: str | os.PathLike, *, dense: bool | None = None,
               compress: bool = False) -> None:
    """Validate ``model`` and write it as ``.json`` or ``.npz`` (by suffix).

    ``dense`` (JSON only): force dense or sparse transition matrices; None
    chooses dense for small models.  ``compress`` (npz only): zip deflate.
    Floats are written exactly (shortest repr), so ``load_model`` round-trips.
    The file is written atomically (:mod:`pctl_varpomdp._atomic`): a failed or
    interrupted save leaves the previous file as it was.
    """
    source = str(path)
    path = Path(path)
    suffix = _suffix(path, source)
    validate_model(model)
    try:
        if suffix == ".npz":
            with atomic_open(path, "wb") as fh:
                save_npz(model, fh, compress=compress)
        else:
            with atomic_open(path, "w", encoding="utf-8") as fh:
                write(to_dict(model, dense=dense, plain=False), fh.write)
    except OSError as err:
        raise ModelError([("", f"cannot write file: {err.strerror or err}")], source=source) from None


def model_from_dict(obj: object, *, source: str | None = None) -> VarPomdp:
    """Build a model from a parsed ``var-pomdp/1`` JSON object (all problems reported together)."""
    return from_dict(obj, source=source)


def model_to_dict(model: VarPomdp, *, dense: bool | None = None) -> dict:
    """The ``var-pomdp/1`` JSON object of ``model`` (plain lists, floats, strings)."""
    return to_dict(model, dense=dense)


def validate_model(model: VarPomdp) -> None:
    """Check an in-memory model (e.g. one built by the learner) like a loaded file.

    Raises ModelError listing every problem; paths use the JSON layout
    (``transitions.<action>[row][col]``, ``observations.modes.<state>.cov``, ...).
    """
    if not isinstance(model, VarPomdp):
        raise ModelError([("", f"expected a VarPomdp, got {type(model).__name__}")])
    problems = Problems()
    parts = parts_of(model, problems)
    if parts is not None:
        check_parts(parts, problems)
    if problems:
        raise ModelError(problems.items, source=model.name or None)


def _suffix(path: Path, source: str) -> str:
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ModelError([("", f"unsupported model file type {path.suffix or '(no suffix)'!r}; "
                               f"use .json or .npz")], source=source)
    return suffix
