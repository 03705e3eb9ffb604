"""`compare_with_truth` (segment --truth) against a brute-force matching over all injections."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pctl_varpomdp.learning.annotations import read_truth_file
from pctl_varpomdp.errors import DataError
from pctl_varpomdp.learning.metrics import compare_with_truth, hamming_distance


def _brute_force(modes, truth, k, c):
    """Smallest error fraction over every one-to-one map of modes into annotations (modes may be
    left unmatched when k > c): enumerate all of them."""
    z, t = np.concatenate(modes), np.concatenate(truth)
    ok = (z >= 0) & (t >= 0)
    z, t = z[ok], t[ok]
    best = z.size
    slots = list(range(c)) + [None] * max(k - c, 0)
    for perm in set(itertools.permutations(slots, k)):
        errors = sum(1 for a, b in zip(z, t) if perm[a] != b)
        best = min(best, errors)
    return best / z.size if z.size else 0.0


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 4), st.integers(1, 4), st.lists(st.integers(3, 12), min_size=1, max_size=3), st.data())
def test_hamming_is_the_brute_force_optimum(k, c, lengths, data):
    modes = [np.array(data.draw(st.lists(st.integers(-1, k - 1), min_size=n, max_size=n))) for n in lengths]
    truth = [np.array(data.draw(st.lists(st.integers(-1, c - 1), min_size=n, max_size=n))) for n in lengths]
    cmp = compare_with_truth(modes, truth, k, c)
    assert abs(cmp.hamming - _brute_force(modes, truth, k, c)) <= 1e-12
    assert abs(cmp.hamming - hamming_distance(truth, modes)) <= 1e-12
    # the matching is one-to-one and the per-series errors add up to the total
    used = cmp.matching[cmp.matching >= 0]
    assert used.size == np.unique(used).size
    rows = sum(r for r, _ in cmp.series)
    errors = sum(e for _, e in cmp.series)
    assert rows == cmp.confusion.sum() and (rows == 0 or abs(errors / rows - cmp.hamming) <= 1e-12)


def test_confusion_and_matching_on_a_known_case():
    modes = [np.array([-1, 0, 0, 1, 1, 2]), np.array([2, 2, 0])]
    truth = [np.array([3, 1, 1, 0, 0, 0]), np.array([0, -1, 1])]
    cmp = compare_with_truth(modes, truth, 3, 4)
    assert cmp.confusion.tolist() == [[0, 3, 0, 0], [2, 0, 0, 0], [2, 0, 0, 0]]
    # m0 -> 1 (3 rows); m1 or m2 -> 0 (2 rows), the other matches nothing it shares a row with
    assert cmp.matching[0] == 1 and sorted(cmp.matching[1:].tolist()) == [-1, 0]
    assert cmp.hamming == pytest.approx(2 / 7, abs=1e-15)


def test_truth_file_errors(tmp_path):
    bad = tmp_path / "t.json"
    bad.write_text('{"series": [{"modes": [0, 1]}]}')
    with pytest.raises(DataError, match=r"series\[0\] has 2 annotations but a.csv has 3 data rows"):
        read_truth_file(str(bad), [3], ["a.csv"])
    with pytest.raises(DataError, match="1 annotated series for 2 data series"):
        read_truth_file(str(bad), [2, 2], ["a.csv", "b.csv"])
    bad.write_text('{"modes": ["walk"], "series": [{"modes": [0, 1]}]}')
    with pytest.raises(DataError, match="annotation 1 but only 1 names"):
        read_truth_file(str(bad), [2], ["a.csv"])
    bad.write_text("[1, 2]")
    with pytest.raises(DataError, match="one entry per data series"):
        read_truth_file(str(bad), [2], ["a.csv"])
    bad.write_text('{"series": [{"modes": ["jog", null, "", "walk"]}]}')
    ann = read_truth_file(str(bad), [4], ["a.csv"])
    assert ann.names == ("jog", "walk") and ann.ids[0].tolist() == [0, -1, -1, 1]
