"""Storm's explicit DRN format (``.drn``): a vectorised reader and a writer.

Grammar (Storm's ``DirectEncodingParser``): a header of ``@type: DTMC|MDP|POMDP``,
``@value_type: double|rational`` (optional), ``@parameters`` / ``@reward_models``
(each followed by one line), ``@nr_states`` / ``@nr_choices`` (each followed by a
number) and ``@model``, then one block per state, in id order 0, 1, ...::

    state <id> [{<observation>}] [[<reward>, ...]] [<label> | "<label with spaces>"]...
        action <name> [[<reward>, ...]]
            <target> : <probability>

``//`` lines and empty lines are skipped anywhere; indentation is free.  A state's
choices are identified by position (labels may repeat, e.g. two ``__NOLABEL__``);
transitions before a state's first ``action`` line belong to its first choice.
Probabilities are decimals or, with ``@value_type: rational``, fractions ``p/q``.

Mapping onto :class:`VarPomdp`:

* states are named by their ids (``"0"``, ``"1"``, ...); labels become label masks
  (Storm's ``init`` and ``deadlock`` included);
* a choice's action is the pair (label, occurrence of that label within the state):
  the first ``a`` choice of every state is action ``a``, a second one ``a#2``, and so
  on, so every state enables its own choices and nothing else (no self-loops are
  added).  For POMDPs this is Storm's canonic form (choices matched by label), and
  states with the same observation must offer the same labels.  A DTMC has one action;
* the initial belief is uniform over the states labelled ``init`` (Storm reports
  one value per initial state instead; with one initial state the two agree);
* POMDP observations ``{z}`` are deterministic observations named ``str(z)``;
* reward models are ignored (PCTL here has no rewards): the model's metadata says so;
* a choice whose probabilities sum to 1 within :data:`ROUNDING_TOL` per successor (but
  not within the 1e-9 of the JSON format) is renormalised, and its sum as written is kept in
  ``metadata["written_row_sums"]``: a file rounded to 6 digits has 1/3 as 0.333333, Storm
  reads it as written, and the checker widens every bracket to contain both readings
  (:mod:`pctl_varpomdp.checking.written`).

The reader is vectorised: line classes, targets and probabilities come from numpy
passes over the whole text and ``bytes.split``/``float`` over the transition block;
only state and action lines are touched one by one.  Every problem names its line.
"""

from __future__ import annotations

import io
import re
import warnings
from fractions import Fraction

import numpy as np
import scipy.sparse as sp

from ..errors import ModelError
from ._checks import MAX_LISTED, TOL, Problems, check_enabled, fmt
from .sparse import gather_rows
from .varpomdp import DiscreteObservations, VarPomdp

EMPTY_LABELS = "// labels without states:"  # writer's comment line, read back (other readers skip it)
WRITTEN_KEY = "written_row_sums"  # read by pctl_varpomdp.checking.written (model -> check, one way)

TYPES = ("DTMC", "MDP", "POMDP")
VALUE_TYPES = ("double", "rational")
ROUNDING_TOL = 1e-6  # per successor of a choice: 6 significant digits are within 5e-7 of the value
NOLABEL = "__NOLABEL__"
CHUNK_LINES = 1 << 20  # transition lines tokenised at once (bounds the temporary token lists)
_LABEL = re.compile(r'"([^"]+?)"(?=\s|$|")|([^\s"]+)')
_SPACE, _TAB, _CR, _NL, _COLON, _SLASH, _HASH = 32, 9, 13, 10, 58, 47, 35


class _Problems(Problems):
    """Problems located by 1-based line number."""

    def at(self, line: int, message: str) -> None:
        self.add(f"line {line}", message)

    def capped_lines(self, idx: np.ndarray, line_of, message_of, what: str) -> None:
        self.add_capped(np.asarray(idx), lambda k: f"line {line_of(k)}", message_of, summary_path="", what=what)


def read_drn(data: bytes, source: str | None = None, name: str = "") -> VarPomdp:
    """Parse DRN text (bytes) into a validated model; ModelError with line numbers otherwise."""
    header, body_start, body_line = _header(data, source)
    return _Body(data, body_start, body_line, header, source, name).model()


# -- header -------------------------------------------------------------------

def _header(data: bytes, source):
    """Parse up to ``@model``: (header dict, byte offset of the body, line number of its first line)."""
    problems = _Problems()
    head: dict = {"type": None, "value_type": None, "parameters": [], "reward_models": [],
                  "nr_states": None, "nr_choices": None, "empty_labels": []}
    pos, line_no = 0, 0

    def next_line():
        nonlocal pos, line_no
        if pos >= len(data):
            return None
        end = data.find(b"\n", pos)
        end = len(data) if end < 0 else end
        raw = data[pos:end].rstrip(b"\r")
        pos, line_no = end + 1, line_no + 1
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError:
            raise ModelError([(f"line {line_no}", "not UTF-8 text")], source=source) from None

    def fail(message: str):
        raise ModelError([(f"line {max(line_no, 1)}", message)], source=source)

    while True:
        line = next_line()
        if line is None:
            fail("reached the end of the file before '@model' (not a DRN file?)")
        if line.startswith(EMPTY_LABELS):
            head["empty_labels"] += [a or b for a, b in _LABEL.findall(line[len(EMPTY_LABELS):])]
        if not line or line.startswith("//"):
            continue
        if line.startswith("@type:"):
            kind = line[6:].strip()
            if head["type"] is not None:
                fail("@type declared twice")
            if kind not in TYPES:
                what = {"CTMC": "continuous-time", "MA": "Markov automata", "S2PG": "game"}.get(kind)
                fail(f"model type {kind!r} is not supported; use {', '.join(TYPES)}"
                     + (f" ({what} models have no PCTL semantics here)" if what else ""))
            head["type"] = kind
        elif line.startswith("@value_type:"):
            vt = line[12:].strip()
            if vt not in VALUE_TYPES:
                fail(f"value type {vt!r} is not supported; use double or rational"
                     + (" (instantiate the parameters first, e.g. with Storm)" if vt == "parametric" else "")
                     + (" (interval models: use the var-pomdp/1 JSON format with lower/upper bounds)"
                        if "interval" in vt else ""))
            head["value_type"] = vt
        elif line in ("@parameters", "@reward_models"):
            nxt = next_line()
            names = (nxt or "").split()
            if line == "@parameters" and names:
                fail(f"parametric models are not supported (parameters {' '.join(names)}); "
                     f"instantiate them first")
            head[line[1:]] = names
        elif line in ("@nr_states", "@nr_choices"):
            nxt = next_line()
            if nxt is None or not nxt.strip().isdigit():
                fail(f"expected a non-negative integer after {line}, got {nxt!r}")
            head[line[1:]] = int(nxt.strip())
        elif line == "@placeholders":
            fail("@placeholders (parametric models) are not supported")
        elif line == "@model":
            break
        else:
            fail(f"unexpected header line {line[:60]!r}; expected @type, @value_type, @parameters, "
                 f"@reward_models, @nr_states, @nr_choices or @model")
    if head["type"] is None:
        problems.at(line_no, "@type must be declared before @model")
    if not head["nr_states"]:
        problems.at(line_no, "@nr_states (a positive number) must be declared before @model")
    if problems:
        raise ModelError(problems.items, source=source)
    return head, pos, line_no + 1


# -- body ---------------------------------------------------------------------

class _Body:
    def __init__(self, data: bytes, start: int, first_line: int, header: dict, source, name: str):
        self.data, self.start, self.first_line = data, start, first_line
        self.head, self.source, self.name = header, source, name
        self.problems = _Problems()
        self.notes: list[str] = []

    def fail_if_problems(self):
        if self.problems:
            raise ModelError(self.problems.items, source=self.source)

    def lineno(self, k) -> int:
        return int(k) + self.first_line

    # line structure ----------------------------------------------------------
    def _lines(self):
        """(bytes, line starts, line ends without CR, first non-blank position) of the body."""
        arr = np.frombuffer(self.data, dtype=np.uint8)[self.start:]
        nl = np.flatnonzero(arr == _NL)
        starts = np.concatenate(([0], nl + 1))
        ends = np.concatenate((nl, [arr.size]))
        if starts[-1] == arr.size:  # text ends with a newline
            starts, ends = starts[:-1], ends[:-1]
        cr = (ends > starts) & (arr[np.maximum(ends - 1, 0)] == _CR)
        ends = ends - cr
        # first non-blank: one pass per leading blank, each over the lines still in their indentation
        fs = starts.copy()
        live = np.flatnonzero(starts < ends)
        while live.size:
            c = arr[fs[live]]
            live = live[(c == _SPACE) | (c == _TAB)]
            fs[live] += 1
            live = live[fs[live] < ends[live]]
        np.minimum(fs, ends, out=fs)
        return arr, starts, ends, fs

    def model(self) -> VarPomdp:
        arr, starts, ends, fs = self._lines()
        n = starts.size
        nonempty = fs < ends
        c0 = np.zeros(n, np.uint8)
        c0[nonempty] = arr[fs[nonempty]]
        c1 = np.zeros(n, np.uint8)
        two = fs + 1 < ends
        c1[two] = arr[fs[two] + 1]
        comment = (c0 == _SLASH) & (c1 == _SLASH)
        is_trans = (c0 >= 48) & (c0 <= 57)
        letters = np.flatnonzero(~is_trans & nonempty)
        is_state = self._prefixed(arr, fs, ends, c0, b"state", letters)
        is_action = self._prefixed(arr, fs, ends, c0, b"action", letters)
        other = nonempty & ~(comment | is_state | is_action | is_trans)
        self.problems.capped_lines(np.flatnonzero(other), lambda k: self.lineno(k),
                                   lambda k: f"cannot parse {self._text(fs[k], ends[k])[:60]!r}; expected "
                                             f"'state <id> ...', 'action <name>', '<target> : <probability>' "
                                             f"or a // comment", "unparsable lines")
        self.fail_if_problems()
        state_lines = np.flatnonzero(is_state)
        if state_lines.size == 0:
            self.problems.at(self.first_line, "no 'state' line after @model")
            self.fail_if_problems()
        first = state_lines[0]
        early = np.flatnonzero((is_action | is_trans)[:first])
        if early.size:
            self.problems.at(self.lineno(early[0]), "action or transition line before the first 'state' line")
            self.fail_if_problems()

        S = self._states(state_lines, fs, ends)
        # state owning each line; choice rows as Storm counts them
        owner = np.cumsum(is_state) - 1
        action_lines = np.flatnonzero(is_action)
        act_owner = owner[action_lines]
        first_action = np.ones(action_lines.size, bool)
        first_action[1:] = act_owner[1:] != act_owner[:-1]
        opens = is_state.copy()
        opens[action_lines[~first_action]] = True  # a non-first action line opens a new choice
        choice_of_line = np.cumsum(opens) - 1
        C = int(choice_of_line[-1]) + 1
        choice_line = np.flatnonzero(opens)          # line opening each choice (state or action line)
        choice_state = owner[choice_line]
        label_line = choice_line.copy()              # the action line naming each choice, if any
        label_line[choice_of_line[action_lines[first_action]]] = action_lines[first_action]
        label_ids, label_names = self._choice_labels(label_line, is_action, fs, ends)
        trans_lines = np.flatnonzero(is_trans)
        targets, probs = self._transitions(arr, starts, ends, fs, trans_lines, is_trans)
        self.fail_if_problems()
        entry_choice = choice_of_line[trans_lines]
        model = self._assemble(S, C, choice_state, label_line, (label_ids, label_names), entry_choice, trans_lines,
                               targets, probs)
        return model

    @staticmethod
    def _prefixed(arr, fs, ends, c0, word: bytes, letters: np.ndarray) -> np.ndarray:
        """Lines whose text starts with ``word`` followed by a blank (or the end, reported later)."""
        out = np.zeros(c0.size, bool)
        out[letters[c0[letters] == word[0]]] = True
        for k, ch in enumerate(word[1:] + b" ", start=1):
            cand = np.flatnonzero(out) if k > 1 else letters[out[letters]]
            inside = fs[cand] + k < ends[cand]
            got = np.zeros(cand.size, bool)
            pos = fs[cand[inside]] + k
            if ch == _SPACE:
                got[inside] = (arr[pos] == _SPACE) | (arr[pos] == _TAB)
                got[~inside] = True  # "state" alone: caught by the state parser
            else:
                got[inside] = arr[pos] == ch
            out[cand[~got]] = False
        return out

    def _text(self, a: int, b: int) -> str:
        return self.data[self.start + int(a):self.start + int(b)].decode("utf-8", errors="replace")

    # states ------------------------------------------------------------------
    def _states(self, state_lines, fs, ends) -> int:
        """Parse every state line: ids in order, observations, labels (collected on self)."""
        pomdp = self.head["type"] == "POMDP"
        declared = self.head["nr_states"]
        count = state_lines.size
        if count != declared:
            self.problems.at(self.lineno(state_lines[min(count, declared) - 1]) if count else self.first_line,
                             f"{count} states in the file, but @nr_states declares {declared}")
        labels: dict[str, list[int]] = {}
        obs = np.full(count, -1, dtype=np.int64)
        rewards = False
        base = self.start
        data = self.data
        for i, (a, b) in enumerate(zip((fs[state_lines] + base).tolist(), (ends[state_lines] + base).tolist())):
            text = data[a + 6:b]
            head, rest = (text.split(None, 1) + [b"", b""])[:2]
            if not head.isdigit() or int(head) != i:
                got = head.decode("utf-8", "replace") or "nothing"
                self.problems.at(self.lineno(state_lines[i]), f"expected state id {i} (ids must be 0, 1, 2, ... in "
                                                              f"order), got {got!r}")
                if len(self.problems) >= MAX_LISTED:
                    break
                continue
            if not rest:
                continue
            rest = rest.strip()
            if rest.startswith(b"{"):
                close = rest.find(b"}")
                token = rest[1:close].strip() if close > 0 else b""
                if not pomdp or close < 0 or not token.isdigit():
                    self.problems.at(self.lineno(state_lines[i]),
                                     "observation {...} on a state of a " + self.head["type"] if not pomdp else
                                     f"malformed observation {rest[:20].decode('utf-8', 'replace')!r}; expected "
                                     f"{{<non-negative integer>}}")
                    continue
                obs[i] = int(token)
                rest = rest[close + 1:].strip()
            if rest.startswith(b"["):
                close = rest.find(b"]")
                if close < 0:
                    self.problems.at(self.lineno(state_lines[i]), "reward list '[' without ']'")
                    continue
                rewards = True
                rest = rest[close + 1:].strip()
            if rest:
                try:
                    rest_text = rest.decode("utf-8")
                except UnicodeDecodeError:
                    self.problems.at(self.lineno(state_lines[i]), "labels are not UTF-8 text")
                    continue
                for quoted, plain in _LABEL.findall(rest_text):
                    labels.setdefault(quoted or plain, []).append(i)
        if pomdp:
            missing = np.flatnonzero(obs < 0)
            self.problems.capped_lines(missing, lambda k: self.lineno(state_lines[k]),
                                       lambda k: f"state {k} of a POMDP has no observation {{z}}",
                                       "states without observations")
        self.fail_if_problems()
        if rewards or self.head["reward_models"]:
            self.notes.append("reward models ignored (PCTL here has no reward operator)")
        self.labels, self.observation, self.state_lines = labels, obs, state_lines
        return count

    def _choice_labels(self, label_line, is_action, fs, ends) -> tuple[np.ndarray, list[str]]:
        """(label id of each choice, label names): the name after 'action'; implicit first
        choices (transitions right after the state line) are __NOLABEL__."""
        base, data = self.start, self.data
        has = is_action[label_line]
        lines = label_line[has]
        arr = np.frombuffer(data, dtype=np.uint8)
        start = fs[lines] + base + 7
        limit = ends[lines] + base
        while True:  # extra blanks after "action"
            live = np.flatnonzero(start < limit)
            blank = live[(arr[start[live]] == _SPACE) | (arr[start[live]] == _TAB)]
            if blank.size == 0:
                break
            start[blank] += 1
        stop = start.copy()
        live = np.arange(lines.size)
        while live.size:  # the name runs to the next blank: one pass per character of the longest name
            live = live[stop[live] < limit[live]]
            c = arr[stop[live]]
            live = live[(c != _SPACE) & (c != _TAB)]
            stop[live] += 1
        width = int((stop - start).max(initial=1))
        cols = np.arange(max(width, 1))
        grid = arr[np.minimum(start[:, None] + cols, arr.size - 1)]
        grid[cols >= (stop - start)[:, None]] = 0
        raw = np.ascontiguousarray(grid).view(f"S{max(width, 1)}").ravel()
        uniq, inverse = np.unique(raw, return_inverse=True)
        names = [u.decode("utf-8", "replace") for u in uniq.tolist()]
        ids = np.full(label_line.size, -1, dtype=np.int64)
        ids[has] = inverse.ravel()
        if not has.all():
            if NOLABEL not in names:
                names.append(NOLABEL)
            ids[~has] = names.index(NOLABEL)
        bad = [i for i, lab in enumerate(names) if not lab or lab.startswith("[")]
        where = np.flatnonzero(np.isin(ids, bad))
        self.problems.capped_lines(where, lambda k: self.lineno(label_line[k]),
                                   lambda k: "'action' without a name (Storm writes __NOLABEL__ for unnamed "
                                             "choices)", "actions without names")
        return ids, names

    # transitions -------------------------------------------------------------
    def _transitions(self, arr, starts, ends, fs, trans_lines, is_trans):
        """(targets int64, probabilities float64) of every transition line, in file order.

        The other lines are turned into '#' comments in a copy of the body, which numpy's C
        ``loadtxt`` then parses as two ':'-separated columns in one call (targets are exact as
        floats below 2**53); only on failure (or fractions) are lines looked at one by one.
        """
        m = trans_lines.size
        if m == 0:
            return np.zeros(0, np.int64), np.zeros(0)
        def in_transitions(byte: int) -> bool:
            if self.data.find(bytes([byte]), self.start) < 0:  # memchr: no numpy pass in the usual case
                return False
            at = np.flatnonzero(arr == byte)
            return bool(at.size) and bool(is_trans[np.searchsorted(starts, at, side="right") - 1].any())

        # '#' would start a comment inside a transition line; '/' is a fraction (line by line)
        if not in_transitions(_HASH) and not in_transitions(_SLASH):
            text = arr.copy()
            other = np.flatnonzero(~is_trans & (fs < ends))
            text[starts[other]] = _HASH
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("error")  # e.g. "input contained no data"
                    table = np.loadtxt(io.BytesIO(text.tobytes()), delimiter=":", dtype=np.float64,
                                       ndmin=2, comments="#")
                if table.shape == (m, 2):
                    targets = table[:, 0]
                    whole = (targets >= 0) & (targets == np.floor(targets)) & (targets < 2**53)
                    if whole.all():
                        return targets.astype(np.int64), np.ascontiguousarray(table[:, 1])
            except (ValueError, UnicodeDecodeError, Warning):
                pass
        return self._transitions_slowly(fs, ends, trans_lines)

    def _transitions_slowly(self, fs, ends, trans_lines):
        """Line by line: fractions ``p/q``, and the exact line of every malformed entry."""
        base, data = self.start, self.data
        m = trans_lines.size
        targets = np.zeros(m, np.int64)
        probs = np.zeros(m)
        bad: list[tuple[int, str]] = []
        for k, (x, y) in enumerate(zip((fs[trans_lines] + base).tolist(), (ends[trans_lines] + base).tolist())):
            line = data[x:y]
            left, colon, right = line.partition(b":")
            left, right = left.strip(), right.strip()
            if not colon or not left or not right or b":" in right or len(right.split()) != 1:
                bad.append((k, f"expected '<target> : <probability>', got {line.decode('utf-8', 'replace')[:60]!r}"))
            elif not left.isdigit():
                bad.append((k, f"target state must be a non-negative integer, got "
                               f"{left.decode('utf-8', 'replace')!r}"))
            elif len(left) > 18:
                bad.append((k, f"target state {left[:30].decode('ascii')}... out of range 0..{self.head['nr_states'] - 1}"))
            else:
                targets[k] = int(left)
                try:
                    probs[k] = float(right)
                except ValueError:
                    try:
                        probs[k] = float(Fraction(right.decode("ascii")))
                    except (ValueError, ZeroDivisionError, UnicodeDecodeError, OverflowError):
                        bad.append((k, f"probability must be a number or a fraction p/q, got "
                                       f"{right.decode('utf-8', 'replace')[:40]!r}"))
            if len(bad) > MAX_LISTED:
                break
        for k, message in bad[:MAX_LISTED]:
            self.problems.at(self.lineno(trans_lines[k]), message)
        if len(bad) > MAX_LISTED:
            self.problems.add("", "... and more malformed transition lines")
        return targets, probs

    # assembly ----------------------------------------------------------------
    def _assemble(self, S, C, choice_state, choice_line, labels, entry_choice, trans_lines, targets, probs):
        names = _LabelView(*labels)
        problems = self.problems
        line = lambda k: self.lineno(trans_lines[k])  # noqa: E731
        declared = self.head["nr_choices"]
        kind = self.head["type"]
        if declared and declared != C:
            problems.at(self.first_line, f"{C} choices in the file, but @nr_choices declares {declared}")
        out = np.flatnonzero(targets >= S)
        problems.capped_lines(out, line, lambda k: f"target state {targets[k]} out of range 0..{S - 1}",
                              "targets out of range")
        finite = np.isfinite(probs)
        problems.capped_lines(np.flatnonzero(~finite | (probs < 0) | (probs > 1 + TOL)), line,
                              lambda k: f"probability {fmt(probs[k])} is not in [0, 1]", "probabilities outside [0, 1]")
        counts = np.bincount(entry_choice, minlength=C)
        empty = np.flatnonzero(counts == 0)
        problems.capped_lines(empty, lambda c: self.lineno(choice_line[c]),
                              lambda c: f"choice {names[c]!r} of state {choice_state[c]} has no transitions "
                                        f"(a deadlock state needs a self-loop, as Storm adds)", "empty choices")
        self.fail_if_problems()
        # entries sorted by (choice, target); duplicates are errors
        keys = entry_choice.astype(np.int64) * S + targets
        order = None
        if keys.size and not np.all(keys[1:] > keys[:-1]):
            order = np.argsort(keys, kind="stable")
            sk = keys[order]
            dup = np.flatnonzero(sk[1:] == sk[:-1])
            problems.capped_lines(dup, lambda j: self.lineno(trans_lines[order[j + 1]]),
                                  lambda j: f"second transition to state {targets[order[j + 1]]} in the same choice "
                                            f"(first on line {self.lineno(trans_lines[order[j]])})",
                                  "duplicate transitions")
            self.fail_if_problems()
            entry_choice, targets, probs, trans_lines = (x[order] for x in (entry_choice, targets, probs, trans_lines))
        sums = np.bincount(entry_choice, weights=probs, minlength=C)
        dev = np.abs(sums - 1.0)
        # rounded decimals: each successor's probability may be off by half a unit in its last digit
        # (relative slack: the float sum of four 0.249999 lies a hair above 4e-6 from 1)
        problems.capped_lines(np.flatnonzero(dev > ROUNDING_TOL * counts * (1.0 + 1e-9)),
                              lambda c: self.lineno(choice_line[c]),
                              lambda c: f"probabilities of choice {names[c]!r} of state {choice_state[c]} sum to "
                                        f"{fmt(sums[c])}, expected 1", "choices not summing to 1")
        self.fail_if_problems()
        rounded = dev > TOL
        if rounded.any():
            probs = probs / sums[entry_choice] if rounded.all() else np.where(rounded[entry_choice],
                                                                              probs / sums[entry_choice], probs)
            self.notes.append(f"{int(rounded.sum())} choices renormalised: their probabilities summed to 1 only "
                              f"within {float(dev.max()):.1g} (rounded decimals); brackets contain the value of "
                              "the file as written and of the renormalised rows")
        action_of, actions = self._actions(choice_state, labels, choice_line)
        self.fail_if_problems()
        written = None
        if rounded.any():
            ch = np.flatnonzero(rounded)
            written = {"states": [str(s) for s in choice_state[ch].tolist()],
                       "actions": [actions[a] for a in action_of[ch].tolist()], "sums": sums[ch].tolist()}
        enabled, mats = action_matrices(S, len(actions), action_of, choice_state, counts, targets, probs)
        states = tuple(str(i) for i in range(S))
        label_masks = {}
        for lab, members in self.labels.items():
            mask = np.zeros(S, dtype=bool)
            mask[members] = True
            label_masks[lab] = mask
        for lab in self.head["empty_labels"]:     # declared in the writer's comment: no state carries them
            label_masks.setdefault(lab, np.zeros(S, dtype=bool))
        init = label_masks.get("init")
        if init is None or not init.any():
            problems.at(self.first_line, "no state has the label 'init' (DRN marks the initial states with it)")
            self.fail_if_problems()
        belief = init / init.sum()
        if init.sum() > 1:
            self.notes.append(f"{int(init.sum())} initial states: the initial belief is uniform over them; "
                              f"check also reports the value from each initial state, as Storm does")
        observations = None
        if kind == "POMDP":
            ids = np.unique(self.observation)
            observations = DiscreteObservations.deterministic_of(tuple(str(z) for z in ids.tolist()),
                                                                 np.searchsorted(ids, self.observation))
            if not enabled.all():
                self._check_same_actions(enabled, states, actions, observations)
        meta = {"source_format": "drn", "drn_type": kind}
        if self.head["value_type"]:
            meta["drn_value_type"] = self.head["value_type"]
        if self.head["reward_models"]:
            meta["drn_reward_models"] = list(self.head["reward_models"])
        if self.notes:
            meta["notes"] = list(self.notes)
        if written is not None:
            meta[WRITTEN_KEY] = written
        return VarPomdp(states, actions, mats, label_masks, belief, observations=observations,
                        name=self.name, metadata=meta, enabled=None if enabled.all() else enabled)

    def _actions(self, choice_state, labels, choice_line):
        """Global action of each choice: (label, occurrence within its state); DTMCs get one action."""
        lab, label_names = labels
        C = lab.size
        if self.head["type"] == "DTMC":
            multi = np.flatnonzero(np.bincount(choice_state) > 1)
            self.problems.capped_lines(multi, lambda s: self.lineno(self.state_lines[s]),
                                       lambda s: f"state {s} of a DTMC has {np.bincount(choice_state)[s]} choices; "
                                                 f"declare '@type: MDP' for nondeterministic models",
                                       "DTMC states with several choices")
            used = np.unique(lab)
            return np.zeros(C, dtype=np.int64), (label_names[used[0]] if used.size == 1 else "0",)
        action_of, actions, firsts = actions_by_label(choice_state, lab, label_names)
        if len(set(actions)) != len(actions):
            seen: dict[str, int] = {}
            for a, c in zip(actions, firsts.tolist()):
                if a in seen:
                    self.problems.at(self.lineno(choice_line[c]),
                                     f"action name {a!r} clashes with the name given to a repeated label "
                                     f"(line {self.lineno(choice_line[seen[a]])}); rename the label")
                seen.setdefault(a, c)
        return action_of, actions

    def _check_same_actions(self, enabled, states, actions, observations):
        probs = Problems()
        check_enabled(enabled, states, list(actions), probs, observations=observations.probs,
                      observation_names=observations.names)
        for path, message in probs.items:
            where = path.split(".", 1)[1] if path.startswith("enabled.") else None
            if where is not None and where.isdigit():
                s = int(where)
                self.problems.at(self.lineno(self.state_lines[s]),
                                 message + " (choices are matched by label, as in Storm's canonic POMDPs)")
            else:
                self.problems.add(path, message)
        self.fail_if_problems()


def actions_by_label(choice_state: np.ndarray, lab: np.ndarray, label_names: list[str]
                     ) -> tuple[np.ndarray, tuple[str, ...], np.ndarray]:
    """Global action of each choice: (its label, occurrence of that label within its state).

    ``choice_state`` (C,) state of each choice (state-ordered), ``lab`` (C,) label ids into
    ``label_names``.  Returns (action id per choice, action names ``a``, ``a#2``, ... numbered by
    first appearance, the first choice of each action); names may clash (``a#2`` as a label).
    """
    C = lab.size
    names = _LabelView(lab, label_names)
    key = choice_state.astype(np.int64) * len(label_names) + lab
    order = np.argsort(key, kind="stable")
    sk = key[order]
    group_start = np.concatenate(([True], sk[1:] != sk[:-1]))
    rank = np.arange(C) - np.maximum.accumulate(np.where(group_start, np.arange(C), 0))
    occ = np.empty(C, dtype=np.int64)
    occ[order] = rank
    pair = lab * (int(occ.max()) + 1) + occ
    _, first_seen, action_of = np.unique(pair, return_index=True, return_inverse=True)
    appearance = np.argsort(first_seen, kind="stable")
    renumber = np.empty_like(appearance)
    renumber[appearance] = np.arange(appearance.size)
    action_of = renumber[action_of.ravel()]
    firsts = first_seen[appearance]
    actions = tuple(names[c] if occ[c] == 0 else f"{names[c]}#{occ[c] + 1}" for c in firsts.tolist())
    return action_of, actions, firsts


def action_matrices(S: int, A: int, action_of: np.ndarray, choice_state: np.ndarray, counts: np.ndarray,
                    targets: np.ndarray, probs: np.ndarray) -> tuple[np.ndarray, list]:
    """(enabled (S, A), one (S, S) CSR per action) from choice rows: ``counts`` (C,) entries per choice,
    ``targets``/``probs`` the entries sorted by (choice, target); choices are state-ordered."""
    enabled = np.zeros((S, A), dtype=bool)
    enabled[choice_state, action_of] = True
    indptr_c = np.concatenate(([0], np.cumsum(counts)))
    idx = np.int32 if max(S, targets.size) < 2**31 - 1 else np.int64
    mats = []
    positions = np.arange(targets.size)
    for a in range(A):
        ch = np.flatnonzero(action_of == a)
        lens = np.zeros(S, dtype=np.int64)
        lens[choice_state[ch]] = counts[ch]
        indptr = np.concatenate(([0], np.cumsum(lens))).astype(idx)
        take = gather_rows(indptr_c, positions, ch)
        mats.append(sp.csr_array((probs[take], targets[take].astype(idx), indptr), shape=(S, S)))
    return enabled, mats


class _LabelView:
    """``names[c]``: the label of choice c, from label ids and the distinct names."""

    def __init__(self, ids: np.ndarray, names: list[str]):
        self.ids, self.names = ids, names

    def __getitem__(self, c) -> str:
        return self.names[int(self.ids[c])]


# -- writer -------------------------------------------------------------------

_SUFFIXED = re.compile(r"^(.*)#(\d+)$")


def drn_text_chunks(model: VarPomdp, *, initial_support: bool = False):
    """Yield the DRN text of ``model`` in pieces (validated model expected).

    Fully observable models are written as DTMC (one action) or MDP; discrete-observation
    models with deterministic observations as POMDP.  VAR models export their fully
    observable part (the point transitions and labels; observations, intervals and
    history are dropped, as the header comment says).  The initial belief must be
    uniform on its support (DRN marks initial states with the 'init' label) unless
    ``initial_support`` accepts writing just that support.
    """
    S, A = model.num_states, model.num_actions
    b0 = model.initial_belief
    support = b0 > 0
    if not initial_support and not np.allclose(b0[support], 1.0 / support.sum(), rtol=0, atol=1e-12):
        raise ModelError([("initial.belief", "DRN marks initial states with the 'init' label, so only a uniform "
                                             "initial belief can be written; pass initial_support=True to write "
                                             "its support as the initial states")], source=model.name or None)
    notes = []
    if model.is_discrete_pomdp:
        obs = model.observations
        if not obs.deterministic:
            raise ModelError([("observations", "DRN has one observation per state; this model's observations "
                                               "are random (write it as var-pomdp/1 JSON instead)")],
                             source=model.name or None)
        kind = "POMDP"
        ids = _observation_ids(obs.names)
        state_obs = ids[obs.observation_of]
    else:
        kind = "DTMC" if A == 1 else "MDP"
        state_obs = None
        if model.has_var_observations:
            notes.append("fully observable part of a VAR-POMDP: observations dropped")
    if model.is_interval:
        notes.append("point estimates of an interval model: the intervals are dropped")
    if not np.allclose(b0[support], 1.0 / support.sum(), rtol=0, atol=1e-12):
        notes.append("initial states = support of a non-uniform initial belief")
    labels = dict(model.labels)
    if "init" in labels and not np.array_equal(labels["init"], support):
        raise ModelError([("labels.init", "the label 'init' differs from the support of the initial belief; DRN "
                                          "reads 'init' as the initial states (rename the label)")],
                         source=model.name or None)
    labels["init"] = support
    label_names = list(labels)
    for lab in label_names:
        if '"' in lab:
            raise ModelError([(f"labels.{lab}", "DRN labels cannot contain quotation marks")],
                             source=model.name or None)
    shown = [f' "{lab}"' if any(ch.isspace() for ch in lab) else f" {lab}" for lab in label_names]
    masks = np.stack([labels[lab] for lab in label_names]) if label_names else np.zeros((0, S), bool)
    write_names = _written_action_names(model)
    header = ["// Exported by pctl-varpomdp\n"] + [f"// {note}\n" for note in notes]
    empty = [shown[i] for i, lab in enumerate(label_names) if not labels[lab].any()]
    if empty:   # DRN names labels only on the states that carry them: keep the others in a comment
        header.append(EMPTY_LABELS + "".join(empty) + "\n")
    header.append(f"@type: {kind}\n@value_type: double\n@parameters\n\n@reward_models\n\n")
    header.append(f"@nr_states\n{S}\n@nr_choices\n{int(model.enabled.sum())}\n@model\n")
    yield "".join(header)
    stacked = [sp.csr_array(t) for t in model.transitions]
    # process states in blocks, so memory stays bounded on large models
    block = 4096
    for s0 in range(0, S, block):
        s1 = min(S, s0 + block)
        parts = []
        for s in range(s0, s1):
            head = f"state {s}"
            if state_obs is not None:
                head += f" {{{state_obs[s]}}}"
            parts.append(head + "".join(shown[i] for i in np.flatnonzero(masks[:, s]).tolist()) + "\n")
            for a in np.flatnonzero(model.enabled[s]).tolist():
                t = stacked[a]
                lo, hi = t.indptr[s], t.indptr[s + 1]
                parts.append(f"\taction {write_names[s][a]}\n")
                parts.append("".join(map("\t\t{} : {!r}\n".format, t.indices[lo:hi].tolist(),
                                         t.data[lo:hi].tolist())))
        yield "".join(parts)


def _observation_ids(names) -> np.ndarray:
    """DRN observation numbers: the names themselves when they are distinct integers, else positions."""
    try:
        ids = np.asarray([int(n) for n in names], dtype=np.int64)
        if (ids >= 0).all() and np.unique(ids).size == ids.size and all(str(i) == n for i, n in zip(ids, names)):
            return ids
    except ValueError:
        pass
    return np.arange(len(names), dtype=np.int64)


def _written_action_names(model: VarPomdp) -> list[list[str]]:
    """Per state and action the DRN action label: 'a#k' becomes 'a' again where the reader would
    give that name back (the state enables a, a#2, ..., a#(k-1) too); other names are kept."""
    names = list(model.actions)
    for a in names:
        if any(ch.isspace() for ch in a):
            raise ModelError([("actions", f"DRN action names cannot contain blanks: {a!r}")],
                             source=model.name or None)
    index = {a: i for i, a in enumerate(names)}
    base_of = {}
    for i, a in enumerate(names):
        m = _SUFFIXED.match(a)
        if m and m.group(1) in index and int(m.group(2)) >= 2:
            chain = [m.group(1)] + [f"{m.group(1)}#{k}" for k in range(2, int(m.group(2)))]
            ids = [index.get(c, -1) for c in chain]
            # written in index order, the reader numbers the repeats in this same order
            if min(ids) >= 0 and ids == sorted(ids) and ids[-1] < i:
                base_of[i] = (m.group(1), ids)
    if not base_of:
        return [names] * model.num_states
    out = []
    for s in range(model.num_states):
        row = list(names)
        for i, (base, chain) in base_of.items():
            if model.enabled[s, chain].all():
                row[i] = base
        out.append(row)
    return out
