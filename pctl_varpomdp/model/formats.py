"""The model file formats by suffix: what every command accepts and says in its ``--help``.

Numpy-free, so that the CLI can build its parser from it; :mod:`pctl_varpomdp.model.io` maps each
suffix to its reader and writer and checks that the two registries agree.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ModelFormat:
    """``suffix`` (lower case, with the dot), a ``name`` for messages, whether the format holds every
    model (``lossless``: intervals and VAR observations included; DRN keeps the fully observable part
    of a learned model only) and whether models can be written to it."""

    suffix: str
    name: str
    lossless: bool
    writable: bool = True


FORMATS = (ModelFormat(".json", "JSON", True), ModelFormat(".npz", "NumPy archive", True),
           ModelFormat(".drn", "Storm's DRN", False),
           ModelFormat(".prism", "PRISM program (the [storm] extra)", False, writable=False))
SUFFIXES: tuple[str, ...] = tuple(f.suffix for f in FORMATS)
WRITABLE_SUFFIXES: tuple[str, ...] = tuple(f.suffix for f in FORMATS if f.writable)
LOSSLESS_SUFFIXES: tuple[str, ...] = tuple(f.suffix for f in FORMATS if f.lossless)


def help_text() -> str:
    """``"model file (.json, .npz, .drn or .prism: PRISM program (the [storm] extra))"``."""
    named = [f.suffix if f.lossless or f.writable else f"{f.suffix}: {f.name}" for f in FORMATS]
    return f"model file ({listing(tuple(named))})"


def listing(suffixes=SUFFIXES) -> str:
    """``".json, .npz or .drn"``."""
    return ", ".join(suffixes[:-1]) + " or " + suffixes[-1] if len(suffixes) > 1 else suffixes[0]
