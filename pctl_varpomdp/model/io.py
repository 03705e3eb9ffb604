"""Reading, writing and validating VAR-POMDP model files (docs/model-format.md).

Formats, chosen by file suffix through the READERS / WRITERS registries (a new
format, e.g. PRISM's ``.tra``/``.lab`` or Cassandra's ``.POMDP``, is one entry):

* ``.json`` — ``"format": "var-pomdp/1"``, human-readable (docs/model-format.md,
  :mod:`._json`);
* ``.npz`` — arrays plus a JSON header, for large models (see :mod:`._npz`);
* ``.drn`` — Storm's explicit format (DTMC, MDP, POMDP; see :mod:`.drn`), whose
  problems are located by line number (``("line 12", "...")``);
* ``.prism`` — PRISM programs, built by Storm (the optional ``[storm]`` extra; see
  :mod:`.prism`), with ``constants`` for the program's undefined constants.

Every problem found in a model is collected and raised together as one
:class:`~pctl_varpomdp.errors.ModelError` whose ``problems`` are
``(json_path, message)`` pairs, e.g.
``("transitions.a1[2]", "row sums to 0.93, expected 1 within 1e-09 (state s2)")``.
"""

from __future__ import annotations

import os
import weakref
from collections.abc import Mapping
from pathlib import Path

from .._atomic import atomic_open
from ..errors import ModelError
from .varpomdp import VarPomdp
from ._checks import Problems
from ._json import FORMAT, from_dict, loads, may_hold_booleans, to_dict, write
from ._npz import load_npz, save_npz
from ._parts import check_parts, parts_of
from .formats import SUFFIXES, WRITABLE_SUFFIXES, listing

__all__ = ["FORMAT", "load_model", "save_model", "model_from_dict", "model_to_dict", "validate_model"]

def _read_json(path: Path, source: str) -> VarPomdp:
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ModelError([("", "not a UTF-8 text file (expected a JSON model)")], source=source) from None
    return from_dict(loads(text, source), source=source, booleans=may_hold_booleans(text))


def _read_drn(path: Path, source: str) -> VarPomdp:
    from .drn import read_drn  # only DRN users pay for the module

    return read_drn(path.read_bytes(), source)


def _read_prism(path: Path, source: str, constants=None, properties=None) -> VarPomdp:
    from .prism import read_prism  # stormpy is imported only for PRISM files

    return read_prism(path, source, constants, properties)


def _write_json(model: VarPomdp, path: Path, options: dict) -> None:
    with atomic_open(path, "w", encoding="utf-8") as fh:
        write(to_dict(model, dense=options.get("dense"), plain=False), fh.write)


def _write_npz(model: VarPomdp, path: Path, options: dict) -> None:
    with atomic_open(path, "wb") as fh:
        save_npz(model, fh, compress=options.get("compress", False))


def _write_drn(model: VarPomdp, path: Path, options: dict) -> None:
    from .drn import drn_text_chunks  # only DRN users pay for the module

    chunks = drn_text_chunks(model, initial_support=options.get("initial_support", False))
    first = next(chunks)  # model-level problems (e.g. a non-uniform initial belief) before the file opens
    with atomic_open(path, "w", encoding="utf-8") as fh:
        fh.write(first)
        for chunk in chunks:
            fh.write(chunk)


READERS = {".json": _read_json, ".npz": load_npz, ".drn": _read_drn, ".prism": _read_prism}
# readers taking the PRISM-only keywords of load_model
SYMBOLIC = (".prism",)
# Models known to be valid (loaded, saved or validated), by identity: check() validates every model
# it is given, and checking a 6-million-transition model twice would cost seconds.  Models are
# frozen; arrays changed in place after validation are the caller's responsibility.
_VALID: "weakref.WeakSet[VarPomdp]" = weakref.WeakSet()
WRITERS = {".json": _write_json, ".npz": _write_npz, ".drn": _write_drn}
assert (tuple(READERS), tuple(WRITERS)) == (SUFFIXES, WRITABLE_SUFFIXES), "model/formats.py lists every format"


def load_model(path: str | os.PathLike, *, constants: Mapping[str, object] | None = None,
               properties: str | None = None) -> VarPomdp:
    """Read and validate a model file (``.json``, ``.npz``, Storm's ``.drn`` or PRISM's ``.prism``).

    PRISM only (needs stormpy, the ``[storm]`` extra): ``constants`` set the program's undefined
    constants (``{"N": 4}``); ``properties`` is PRISM property text whose expression atoms
    (``F correct=1``) Storm turns into labels (docs/model-format.md#prism).
    Raises ModelError naming the file and every problem found in it.
    """
    source = str(path)
    path = Path(path)
    suffix = _suffix(path, source)
    extra = {k: v for k, v in (("constants", constants), ("properties", properties)) if v}
    if extra and suffix not in SYMBOLIC:
        raise ModelError([("", f"{' and '.join(extra)} apply to PRISM models (.prism) only, not to "
                               f"{suffix} files")], source=source)
    if not path.exists():
        raise ModelError([("", "file not found")], source=source)
    if path.is_dir():
        raise ModelError([("", "is a directory, expected a model file")], source=source)
    try:
        model = READERS[suffix](path, source, **extra)
    except OSError as err:
        raise ModelError([("", f"cannot read file: {err.strerror or err}")], source=source) from None
    _VALID.add(model)    # every reader validates what it builds
    return model


def save_model(model: VarPomdp, path: str | os.PathLike, *, dense: bool | None = None,
               compress: bool = False, initial_support: bool = False) -> None:
    """Validate ``model`` and write it as ``.json``, ``.npz`` or ``.drn`` (by suffix).

    ``dense`` (JSON only): force dense or sparse transition matrices; None
    chooses dense for small models.  ``compress`` (npz only): zip deflate.
    Floats are written exactly (shortest repr), so ``load_model`` round-trips.
    DRN: fully observable models as DTMC/MDP, deterministic discrete
    observations as POMDP, VAR models as their fully observable part;
    ``initial_support`` allows a non-uniform initial belief, written as its
    support (DRN's 'init' label cannot carry probabilities).
    The file is written atomically (:mod:`pctl_varpomdp._atomic`): a failed or
    interrupted save leaves the previous file as it was.
    """
    source = str(path)
    path = Path(path)
    suffix = _suffix(path, source, tuple(WRITERS))  # PRISM is read only
    validate_model(model)
    try:
        WRITERS[suffix](model, path, {"dense": dense, "compress": compress, "initial_support": initial_support})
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
    A model that was loaded or has passed before is not checked again.
    """
    if not isinstance(model, VarPomdp):
        raise ModelError([("", f"expected a VarPomdp, got {type(model).__name__}")])
    if model in _VALID:
        return
    problems = Problems()
    parts = parts_of(model, problems)
    if parts is not None:
        check_parts(parts, problems)
    if problems:
        raise ModelError(problems.items, source=model.name or None)
    _VALID.add(model)


def _suffix(path: Path, source: str, known: tuple[str, ...] = SUFFIXES) -> str:
    suffix = path.suffix.lower()
    if suffix not in known:
        raise ModelError([("", f"unsupported model file type {path.suffix or '(no suffix)'!r}; "
                               f"use {listing(known)}")], source=source)
    return suffix
