"""Loading property files (or property text) with ``--const`` overrides."""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path

from pctl_varpomdp.errors import SpecError
from pctl_varpomdp.logic import ast as A
from pctl_varpomdp.logic.constants import parse_const_options
from pctl_varpomdp.logic.parser import parse_file

PROPERTY_SUFFIXES = (".pctl", ".props", ".prop", ".pctl.txt")


def _looks_like_path(arg: str) -> bool:
    # a .pctl/.props name, or any one-token name with an extension (props.txt, dir/spec.prism): no
    # formula has that shape, so a missing file is reported as one rather than parsed as a formula
    if any(ch in arg for ch in '"[]\n') or " " in arg.strip():
        return False
    return arg.lower().endswith(PROPERTY_SUFFIXES) or re.fullmatch(r"[\w.~/\\-]*\.[A-Za-z]\w*", arg) is not None


def is_existing_file(arg: str) -> bool:
    """Is ``arg`` the path of an existing file (False for formula text, even very long text)?"""
    try:
        return len(arg) < 4096 and "\n" not in arg and Path(arg).is_file()
    except (OSError, ValueError):
        return False


def _is_other_path(arg: str) -> bool:
    """An existing path that is not a regular file (a directory, /dev/null, a FIFO)."""
    if len(arg) >= 4096 or "\n" in arg or not arg.strip() or any(ch in arg for ch in '"[]'):
        return False
    try:
        path = Path(arg)
        return path.exists() and not path.is_file()
    except (OSError, ValueError):
        return False


def read_property_text(path_or_text: str) -> tuple[str, str]:
    """``(text, source)``: the file's contents if the argument is an existing file, else the argument."""
    arg = str(path_or_text)
    path = Path(arg)
    if is_existing_file(arg):
        try:
            return path.read_text(encoding="utf-8"), arg
        except UnicodeDecodeError as err:
            raise SpecError(f"{arg}: not a UTF-8 text file ({err.reason} at byte {err.start})") from None
        except OSError as err:
            raise SpecError(f"{arg}: cannot read the property file ({err.strerror or err})") from None
    if _is_other_path(arg):
        raise SpecError(f"{arg}: is a directory or special file, expected a property file (.pctl/.props) "
                        "or a formula such as 'P<=0.1 [ F<=10 \"crash\" ]'")
    if _looks_like_path(arg):
        raise SpecError(f"property file {arg} not found (give an existing .pctl/.props file or a formula "
                        "such as 'P<=0.1 [ F<=10 \"crash\" ]')")
    return arg, "<formula>"


def load_properties(path_or_text: str, *, constants: Mapping[str, str | int | float | bool] | None = None
                    ) -> A.PropertyFile:
    """Read a property file (if the argument is an existing path) or parse the text as a property list.

    ``constants`` are ``--const NAME=VALUE`` overrides (strings are parsed:
    ``"4"`` -> int, ``"0.5"`` -> float, ``"true"``); they set constants
    declared without a value (``const int K;``), replace declared values, and
    may define constants the properties use without declaring.  Raises
    SpecError for malformed text, undefined or duplicated constants, and
    overrides that name no constant of the file.
    """
    text, source = read_property_text(path_or_text)
    return parse_file(text, source=source, overrides=constants)


def load_property_argument(arg: str, const_items, *, require_properties: bool = False):
    """The PropertyFile of a FILE_OR_FORMULA argument with ``--const`` items (what ``parse`` and ``check`` read).

    A positioned error in a file names the file under the caret; an input
    without properties (and, unless ``require_properties``, without
    constants) is an error.
    """
    constants = parse_const_options(const_items)
    try:
        pfile = load_properties(arg, constants=constants or None)
    except SpecError as err:
        if err.line is None or not is_existing_file(arg):
            raise
        # name the file under the caret, keeping "line L, column C:" first
        raise type(err)(err.message, line=err.line, column=err.column,
                        context=(err.context + "\n" if err.context else "") + f"  (in {arg})",
                        expected=err.expected) from None
    if not pfile.properties and (require_properties or not pfile.constants):
        raise SpecError(f"no properties in {arg!r} (only comments, constants or nothing): write one per "
                        "statement, e.g. P<=0.1 [ F<=10 \"crash\" ];")
    return pfile
