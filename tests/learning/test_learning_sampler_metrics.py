"""Hamming distance after Hungarian matching, number of modes, R-hat and ESS."""

import numpy as np
import pytest

from pctl_varpomdp.learning import diagnostics
from pctl_varpomdp.learning.metrics import hamming_distance, num_modes


def test_reference_example():
    true = np.array([1] * 50 + [2] * 50)
    est = np.array([5] * 33 + [10] * 33 + [11] * 34)
    assert hamming_distance(true, est) == pytest.approx(0.33)


def test_unmatched_labels_are_errors_and_minus_one_ignored():
    true = [np.array([-1, 0, 0, 0, 0]), np.array([-1, 1, 1])]
    est = [np.array([-1, 7, 7, 8, 9]), np.array([-1, 3, 3])]
    # 7<->0 (2 right), 3<->1 (2 right); 8 and 9 unmatched: 2 errors of 6
    assert hamming_distance(true, est) == pytest.approx(2 / 6)
    assert hamming_distance(true, true) == 0.0
    assert num_modes(est) == 4 and num_modes(true) == 2
    # permuted labels are free
    assert hamming_distance(np.array([0, 0, 1, 2]), np.array([5, 5, 3, 4])) == 0.0
    with pytest.raises(ValueError, match="different total lengths"):
        hamming_distance(np.zeros(3), np.zeros(4))


def test_rhat_and_ess():
    rng = np.random.default_rng(0)
    iid = rng.standard_normal((4, 2000))
    assert diagnostics.split_rhat(iid) == pytest.approx(1.0, abs=0.01)
    assert 0.8 * 8000 < diagnostics.ess(iid) < 1.2 * 8000
    ar = np.zeros((4, 2000))
    for t in range(1, 2000):
        ar[:, t] = 0.9 * ar[:, t - 1] + rng.standard_normal(4)
    # AR(1) with rho = 0.9: ESS about N (1 - rho) / (1 + rho)
    assert 0.5 * 8000 / 19 < diagnostics.ess(ar) < 2.0 * 8000 / 19
    shifted = iid + np.array([[0.0], [0.0], [0.0], [3.0]])
    assert diagnostics.split_rhat(shifted) > 1.2
    assert diagnostics.split_rhat(np.ones((2, 10))) == 1.0
