"""The model file formats by suffix: what every command accepts and says in its ``--help``.

Numpy-free, so that the CLI can build its parser from it; :mod:`pctl_varpomdp.model.io` maps each
suffix to its reader and writer and checks that the two registries agree.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ModelFormat:
    """``suffix`` (lower case, with the dot), a ``name`` for messages, and whether the format holds
    every model (``lossless``: intervals and VAR observations included; DRN keeps the fully
    observable part of a learned model only)."""

    suffix: str
    name: str
    lossless: bool


FORMATS = (ModelFormat(".json", "JSON", True), ModelFormat(".npz", "NumPy archive", True),
           ModelFormat(".drn", "Storm's DRN", False))
SUFFIXES: tuple[str, ...] = tuple(f.suffix for f in FORMATS)
LOSSLESS_SUFFIXES: tuple[str, ...] = tuple(f.suffix for f in FORMATS if f.lossless)


def listing(suffixes=SUFFIXES) -> str:
    """``".json, .npz or .drn"``."""
    return ", ".join(suffixes[:-1]) + " or " + suffixes[-1] if len(suffixes) > 1 else suffixes[0]
