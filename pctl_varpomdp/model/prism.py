"""PRISM models (``.prism``) through Storm: the optional ``[storm]`` extra (docs/model-format.md#prism).

Storm (its Python bindings, stormpy >= 2.0) parses the PRISM program, instantiates the constants
given with it and builds the explicit model in memory; this module converts Storm's sparse model
into a :class:`VarPomdp` -- one CSR per action (choices matched by label, as for DRN files:
:func:`.drn.actions_by_label`), state labels, Storm's observations for POMDPs, uniform initial
belief over Storm's initial states.  There is no PRISM parser here: every message about the
program is Storm's (with its line and column).

Atomic propositions that are expressions over variables (PRISM's ``F correct=1``) have no label in
the program; :func:`storm_property_texts` parses properties with Storm against the program, and
building with those properties makes Storm add one label per maximal expression, named as Storm
prints it (``"(correct = 1)"``); the returned property texts refer to those labels in quotes.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..errors import ModelError, SpecError
from .drn import NOLABEL, action_matrices, actions_by_label
from .varpomdp import DiscreteObservations, VarPomdp

INSTALL_HINT = ("reading PRISM files needs Storm's Python bindings (stormpy >= 2.0): "
                "pip install 'pctl_varpomdp[storm]'")
_KINDS = ("DTMC", "MDP", "POMDP")


def _stormpy(source: str):
    try:
        import stormpy  # optional extra 'storm'
        import stormpy.pomdp  # noqa: F401
    except ImportError:
        raise ModelError([("", INSTALL_HINT)], source=source) from None
    return stormpy


@contextlib.contextmanager
def _storm_messages():
    """Keep what Storm's C++ logger writes to file descriptors 1 and 2 off the terminal: its errors
    repeat the exception's text, which is reported instead."""
    sys.stdout.flush()
    sys.stderr.flush()
    with tempfile.TemporaryFile("w+b") as sink:
        saved = [os.dup(1), os.dup(2)]
        os.dup2(sink.fileno(), 1)
        os.dup2(sink.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)


def _storm_error(err: Exception) -> str:
    """Storm's exception text without the C++ exception class prefix, e.g. 'Parsing error at 3:5: ...'."""
    text = str(err).strip()
    return re.sub(r"^\w+Exception:\s*", "", text) or type(err).__name__


def parse_program(path: str | os.PathLike):
    """Storm's PRISM program of ``path``; ModelError with Storm's message (line and column) for a bad file."""
    source = str(path)
    stormpy = _stormpy(source)
    if not Path(path).is_file():
        raise ModelError([("", "file not found")], source=source)
    try:
        with _storm_messages():
            return stormpy.parse_prism_program(str(path))
    except RuntimeError as err:
        raise ModelError([("", f"Storm cannot parse the PRISM program: {_storm_error(err)}")], source=source) from None


def constant_names(program) -> set[str]:
    """Names of the constants ``program`` declares (with or without a value)."""
    return {c.name for c in program.constants}


def instantiate(program, constants: Mapping[str, object] | None, source: str):
    """``program`` with its undefined ``constants`` set (``--const`` strings or values); ModelError naming
    unknown, already defined or missing constants."""
    stormpy = _stormpy(source)
    constants = dict(constants or {})
    declared = {c.name: c for c in program.constants}
    problems = []
    for name in constants:
        if name not in declared:
            problems.append((f"constant {name}", f"the program declares no constant {name} (declared: "
                                                 f"{', '.join(sorted(declared)) or 'none'})"))
        elif declared[name].defined:
            problems.append((f"constant {name}", f"{name} already has a value in the program; only undefined "
                                                 "constants (const int N;) can be set"))
    missing = sorted(c.name for c in program.constants if not c.defined and c.name not in constants)
    if missing:
        problems.append(("", f"undefined constants {', '.join(missing)}: set them, e.g. "
                             f"--const {missing[0]}=4 (or constants={{{missing[0]!r}: 4}})"))
    if problems:
        raise ModelError(problems, source=source)
    if not constants:
        return program
    values = {k: _storm_value(k, v, source) for k, v in constants.items()}
    try:
        with _storm_messages():
            return stormpy.instantiate_constants(program, values)[0]
    except (RuntimeError, ValueError, TypeError) as err:
        raise ModelError([("", f"Storm cannot set the constants {values}: {_storm_error(err)}")],
                         source=source) from None


def _storm_value(name: str, value, source: str):
    """A ``--const`` string as Storm's value: bool, int or float by its spelling."""
    if not isinstance(value, str):
        return value
    text = value.strip()
    if text in ("true", "false"):
        return text == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    raise ModelError([(f"constant {name}", f"value {value!r} is not an integer, a number or true/false")],
                     source=source)


def storm_properties(program, text: str, source: str = "<properties>"):
    """Storm's parse of PRISM property ``text`` against ``program``; SpecError with Storm's message."""
    stormpy = _stormpy(source)
    try:
        with _storm_messages():
            return stormpy.parse_properties(text, program)
    except RuntimeError as err:
        raise SpecError(f"{source}: Storm cannot parse the properties: {_storm_error(err)}") from None


def storm_property_texts(program, properties, model: VarPomdp) -> list[str]:
    """This project's text of each Storm property: Storm's print with its expression labels quoted.

    ``model`` is the model built with ``properties``: its labels that the program does not define are
    the expression labels Storm added (named by their print).
    """
    own = {label.name for label in program.labels} | {"init", "deadlock"}
    added = sorted((name for name in model.labels if name not in own), key=len, reverse=True)
    # quoted labels stay as they are; an expression label is matched whole (longest first)
    pattern = re.compile('"[^"]*"' + "".join("|" + re.escape(name) for name in added))
    out = []
    for prop in properties:
        body = pattern.sub(lambda m: m.group(0) if m.group(0).startswith('"') else f'"{m.group(0)}"',
                           str(prop.get_raw_formula()))
        out.append(f'"{prop.get_name()}": {body}' if prop.get_name() and not prop.get_name().isdigit() else body)
    return out


def build_model(program, properties: Sequence = (), *, source: str, name: str = "") -> VarPomdp:
    """Build ``program`` with Storm (all labels, plus the expression labels of ``properties``) and convert it."""
    stormpy = _stormpy(source)
    try:
        with _storm_messages():
            # Storm makes the target states of a single formula terminal (absorbing, unlabelled
            # self-loops), which changes the model for every other question; with the formula listed
            # twice it builds the program as written
            formulas = list(properties) * (2 if len(properties) == 1 else 1)
            options = stormpy.BuilderOptions(formulas or None)
            options.set_build_all_labels()
            options.set_build_choice_labels()
            sparse = stormpy.build_model(program, options=options)
            if str(sparse.model_type).endswith("POMDP"):
                sparse = stormpy.pomdp.make_canonic(sparse)
    except RuntimeError as err:
        raise ModelError([("", f"Storm cannot build the model: {_storm_error(err)}")], source=source) from None
    return from_storm(sparse, source=source, name=name)


def from_storm(sparse, *, source: str = "", name: str = "") -> VarPomdp:
    """A :class:`VarPomdp` of Storm's sparse DTMC, MDP or POMDP (floating-point values)."""
    kind = str(sparse.model_type).rsplit(".", 1)[-1]
    if kind not in _KINDS:
        raise ModelError([("", f"Storm built a {kind}; only {', '.join(_KINDS)} have PCTL semantics here")],
                         source=source)
    S, C = sparse.nr_states, sparse.nr_choices
    matrix = sparse.transition_matrix
    # stormpy exposes its matrix entry by entry only (no bulk export): one pass over the rows
    rows = [[(e.column, e.value) for e in matrix.get_row(r)] for r in range(C)]
    counts = np.fromiter(map(len, rows), np.int64, C)
    entries = [entry for row in rows for entry in row]
    targets = np.fromiter((c for c, _ in entries), np.int64, len(entries))
    probs = np.fromiter((v for _, v in entries), float, len(entries))
    row_start = np.asarray(sparse.nondeterministic_choice_indices if kind != "DTMC" else range(S + 1), np.int64)
    choice_state = np.repeat(np.arange(S), np.diff(row_start))
    # sort each choice's entries by target (Storm's rows are sorted already; cheap to make sure)
    order = np.lexsort((targets, np.repeat(np.arange(C), counts)))
    targets, probs = targets[order], probs[order]
    lab, label_names = _choice_labels(sparse, C)
    if kind == "DTMC":  # one action, named as the DRN reader names it
        used = np.unique(lab)
        action_of, actions = np.zeros(C, np.int64), (label_names[used[0]] if used.size == 1 else "0",)
    else:
        action_of, actions, _ = actions_by_label(choice_state, lab, label_names)
    enabled, mats = action_matrices(S, len(actions), action_of, choice_state, counts, targets, probs)
    labels = {}
    for label in sorted(sparse.labeling.get_labels()):
        mask = np.zeros(S, bool)
        mask[list(sparse.labeling.get_states(label))] = True
        labels[label] = mask
    init = np.zeros(S)
    init[list(sparse.initial_states)] = 1.0
    meta = {"source_format": "prism", "storm_type": kind}
    if init.sum() > 1:
        meta["notes"] = [f"{int(init.sum())} initial states: the initial belief is uniform over them "
                         "(Storm reports one value per initial state)"]
    observations = None
    if kind == "POMDP":
        ids = np.asarray(sparse.observations, np.int64)
        uniq = np.unique(ids)
        observations = DiscreteObservations.deterministic_of(tuple(str(z) for z in uniq.tolist()),
                                                             np.searchsorted(uniq, ids))
    from .io import validate_model  # io registers this reader: import at call time

    model = VarPomdp(tuple(str(s) for s in range(S)), actions, mats, labels, init / init.sum(),
                     observations=observations, name=name, metadata=meta,
                     enabled=None if enabled.all() else enabled)
    validate_model(model)
    return model


def _choice_labels(sparse, C: int) -> tuple[np.ndarray, list[str]]:
    """Label id of each choice (a choice with several labels gets them joined by '+'; none: __NOLABEL__)."""
    per_choice: list[list[str]] = [[] for _ in range(C)]
    if sparse.has_choice_labeling():
        labeling = sparse.choice_labeling
        for label in sorted(labeling.get_labels()):
            for c in labeling.get_choices(label):
                per_choice[c].append(label)
    joined = ["+".join(ls) if ls else NOLABEL for ls in per_choice]
    label_names = sorted(set(joined))
    index = {n: i for i, n in enumerate(label_names)}
    return np.fromiter((index[j] for j in joined), np.int64, C), label_names


def read_prism(path: Path, source: str, constants: Mapping[str, object] | None = None,
               properties: str | None = None) -> VarPomdp:
    """The model of a PRISM file (the ``.prism`` entry of :data:`.io.READERS`); ``properties``: PRISM
    property text whose expression atoms become labels."""
    program = instantiate(parse_program(path), constants, source)
    props = storm_properties(program, properties, source) if properties else ()
    return build_model(program, props, source=source, name=Path(path).stem)
