"""Exceptions that reach users.

Every error a user can cause (a malformed formula, model file, data file or
command line) is a subclass of :class:`PctlVarpomdpError`; the CLI prints its
message on stderr and exits with status 2.  Anything else escaping is a bug.
Warnings that a result may not be what was asked for (a sampler that has not
converged or was stopped early) are of class :class:`ConvergenceWarning`.
"""

from __future__ import annotations


class PctlVarpomdpError(Exception):
    """Base class of all user-facing errors (CLI exit status 2)."""


class SpecError(PctlVarpomdpError):
    """A property file or formula is malformed (syntax or semantics).

    ``line`` and ``column`` are 1-based; ``context`` is the offending source
    line followed by a caret line.  ``str(err)`` starts with
    ``line L, column C:`` whenever a position is known.
    """

    def __init__(self, message: str, *, line: int | None = None, column: int | None = None,
                 context: str = "", expected: tuple[str, ...] = ()):
        self.message = message
        self.line = line
        self.column = column
        self.context = context
        self.expected = tuple(expected)
        super().__init__(self._render())

    def _render(self) -> str:
        where = f"line {self.line}, column {self.column}: " if self.line is not None else ""
        text = where + self.message
        if self.context:
            text += "\n" + self.context
        return text


class SpecSyntaxError(SpecError):
    """The text does not follow the PCTL property grammar."""


class UnsupportedConstructError(SpecSyntaxError):
    """A PRISM construct outside PCTL (rewards ``R{..}``, steady state ``S``, filters)."""


class ModelError(PctlVarpomdpError):
    """A model file or in-memory model is invalid.

    ``problems`` lists ``(json_path, what_is_wrong)`` pairs; all problems of a
    file are collected before raising.
    """

    def __init__(self, problems: list[tuple[str, str]] | tuple[tuple[str, str], ...], *, source: str | None = None):
        self.problems = tuple(problems)
        self.source = source
        head = f"{source}: " if source else ""
        lines = [f"{path}: {what}" if path else what for path, what in self.problems]
        if len(lines) == 1:
            message = head + lines[0]
        else:
            message = head + f"{len(lines)} problems:\n" + "\n".join("  " + l for l in lines)
        super().__init__(message)


class OptionError(PctlVarpomdpError, ValueError):
    """A setting with a bad value (a learning option, an estimator parameter); the message starts
    with the setting's name.  Also a ValueError, as scikit-learn raises for a bad estimator parameter."""


class DataError(PctlVarpomdpError):
    """A demonstration data file is unusable; the message names file and row."""


class CheckError(PctlVarpomdpError):
    """A property cannot be checked on this model (e.g. nested P on a POMDP)."""


class OptionalDependencyError(PctlVarpomdpError):
    """An optional extra (e.g. ``plot``) is needed but not installed."""


class LabelError(PctlVarpomdpError):
    """A label names a mode that was not learned.  Nothing is lost: ``learned`` holds the whole
    result (a :class:`pctl_varpomdp.learning.pipeline.Learned`) with the model unlabelled, so a
    caller can save it and label its modes (``pctl-varpomdp label``,
    :func:`pctl_varpomdp.learning.labelling.relabel`: every number as learned) instead of sampling again."""

    def __init__(self, message: str, learned: object):
        super().__init__(message)
        self.learned = learned


class ConvergenceWarning(UserWarning):
    """An iterative fit stopped before it converged (a time limit, a signal) or its chains have not
    mixed (split R-hat above 1.1, too few effective draws), as scikit-learn's warning of that name."""
