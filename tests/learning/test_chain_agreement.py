"""Between-chain diagnostics on synthetic chains with known properties: label-invariant matching,
the rows two chains disagree on, and R-hat of the Hamming trace."""

from __future__ import annotations

import numpy as np
import pytest

from pctl_varpomdp.learning import diagnostics
from pctl_varpomdp.learning.metrics import hamming_distance, match_labels

REF = np.repeat([0, 1, 2, 1], 25)          # 100 rows, three modes


def test_match_labels_undoes_a_relabelling_and_marks_unmatched_labels():
    perm = np.array([7, 3, 5])             # a chain that calls the same modes 7, 3, 5
    assert np.array_equal(match_labels(REF, perm[REF]), REF)
    extra = perm[REF].copy()
    extra[:5] = 9                          # a fourth label: no reference mode left for it
    out = match_labels(REF, extra)
    assert np.all(out[:5] == -2) and np.array_equal(out[5:], REF[5:])
    unlabelled = REF.copy()
    unlabelled[:3] = -1
    assert np.all(match_labels(REF, unlabelled)[:3] == -1)
    with pytest.raises(ValueError, match="different total lengths"):
        match_labels(REF, REF[:-1])


def test_agreement_finds_exactly_the_rows_a_chain_changed():
    relabelled = np.array([2, 0, 1])[REF]            # same segmentation, other labels
    moved = REF.copy()
    moved[30:38] = 2                                 # 8 rows of mode 1 given to mode 2
    samples = [REF, relabelled, moved]
    traces = [np.repeat(s[None], 10, axis=0) for s in samples]
    agree = diagnostics.chain_agreement(samples, traces, reference=0)
    assert agree.pairwise[0, 1] == 0.0 and agree.pairwise[0, 2] == pytest.approx(0.08)
    assert agree.pairwise[1, 2] == pytest.approx(0.08) and np.allclose(agree.pairwise, agree.pairwise.T)
    assert np.array_equal(np.flatnonzero(agree.disagree), np.arange(30, 38))
    assert np.allclose(agree.trace, [[0.0] * 10, [0.0] * 10, [0.08] * 10])
    # two series of 50 rows, each with one conditioning row in front: row numbers of the series
    assert diagnostics.row_runs(agree.disagree, np.array([0, 50, 100]), offset=1) == [[[31, 39]], []]


def test_hamming_trace_rhat_separates_stuck_from_mixing_chains():
    rng = np.random.default_rng(0)
    T, draws = 200, 60
    ref = rng.integers(3, size=T)

    def chain(p):        # each draw relabels a random p-fraction of the reference's rows
        out = np.repeat(ref[None], draws, axis=0)
        flip = rng.random((draws, T)) < p
        out[flip] = rng.integers(3, size=int(flip.sum()))
        return out

    mixing = [chain(0.2), chain(0.2), chain(0.2)]
    stuck = [chain(0.02), chain(0.2), chain(0.5)]
    agree_mixing = diagnostics.chain_agreement([c[-1] for c in mixing], mixing, 0)
    agree_stuck = diagnostics.chain_agreement([c[-1] for c in stuck], stuck, 0)
    assert diagnostics.check_convergence(agree_mixing.trace, "hamming").rhat < 1.1
    assert diagnostics.check_convergence(agree_stuck.trace, "hamming").rhat > 3.0
    # the trace is the Hamming distance of each draw to the reference sample
    assert agree_stuck.trace[2, 5] == pytest.approx(hamming_distance(stuck[0][-1], stuck[2][5]))


def test_chains_with_different_draw_counts_are_cut_to_the_shortest():
    samples = [REF, REF]
    agree = diagnostics.chain_agreement(samples, [np.repeat(REF[None], 12, 0), np.repeat(REF[None], 9, 0)], 1)
    assert agree.trace.shape == (2, 9) and not agree.disagree.any() and agree.reference == 1
