"""Notes that read differently on a negated path formula.

``G phi``, ``phi W psi`` and ``phi R psi`` are checked as ``1 -`` an until, whose engine writes the
notes; a note about how the until's bracket was bounded (which side, which way the value moves
with the horizon) is then wrong as written.  Such a note is a :class:`DualNote`: the text for the
until, and ``negated`` for the formula that negates it, which the checker shows instead.
"""

from __future__ import annotations


class DualNote(str):
    """A note about an until's bracket that has a wording of its own for the negated path formula
    (G, W, R: the checker reports 1 minus the until's bracket and then shows ``negated``)."""

    negated: str

    def __new__(cls, text: str, negated: str) -> "DualNote":
        note = super().__new__(cls, text)
        note.negated = negated
        return note

    def __getnewargs__(self) -> tuple[str, str]:     # pickles (a worker's result) keep both wordings
        return str(self), self.negated


def for_negation(notes: tuple[str, ...]) -> tuple[str, ...]:
    """``notes`` as the negated path formula's result shows them."""
    return tuple(n.negated if isinstance(n, DualNote) else n for n in notes)


__all__ = ["DualNote", "for_negation"]
