"""The motion-capture-like stress generator: shapes, labels, sharing, reproducibility."""

import numpy as np

from pctl_varpomdp.learning.synthetic import mocap_like


def test_mocap_like_shapes_labels_and_sharing():
    lengths = (300, 250, 400)
    series, labels = mocap_like(np.random.default_rng(1), num_behaviours=6, dim=5, lengths=lengths,
                                behaviours_per_series=(2, 3), dwell=(20, 40))
    assert [y.shape for y in series] == [(t, 5) for t in lengths]
    assert all(z[0] == -1 and z[1:].min() >= 0 and z.max() < 6 for z in labels)
    used = [set(z[z >= 0].tolist()) for z in labels]
    assert all(2 <= len(u) <= 3 for u in used)            # a round visits every own behaviour
    assert all(np.isfinite(y).all() for y in series)
    again, _ = mocap_like(np.random.default_rng(1), num_behaviours=6, dim=5, lengths=lengths,
                          behaviours_per_series=(2, 3), dwell=(20, 40))
    assert all(np.array_equal(a, b) for a, b in zip(series, again))
    # unequal units: channel spreads differ by more than a factor of 2
    sd = np.concatenate(series).std(0)
    assert sd.max() / sd.min() > 2
