"""Adding demonstrations to a learned model: Viterbi segmentation under its modes, counts added."""

from __future__ import annotations

import numpy as np
import pytest

from pctl_varpomdp.errors import DataError
from pctl_varpomdp.examples import driving
from pctl_varpomdp.learning.build import build_model
from pctl_varpomdp.learning.more_data import add_demonstrations
from pctl_varpomdp.model.counts import recorded_counts
from pctl_varpomdp.model.intervals import count_transitions, estimate_transitions


def _true_parameter_model(demos):
    """The driving scenario's own AR modes, transitions counted on the true modes of ``demos``."""
    sc = driving.default_scenario()
    segs = [np.where(np.arange(len(d.modes)) >= 1, d.modes, -1) for d in demos]
    return build_model(lags=sc.lags[:, None], offsets=sc.offsets, covs=sc.covs, segmentations=segs,
                       series=[d.observations for d in demos], actions=[d.actions for d in demos],
                       action_names=sc.actions, labels={"off_lane": [3]}, delta=0.01)


def test_extra_demonstrations_are_reproducible_and_independent_of_the_shipped_ones():
    a = driving.extra_demonstrations(2, length=50)
    b = driving.extra_demonstrations(2, length=50)
    np.testing.assert_array_equal(a[1].observations, b[1].observations)
    shipped = driving.simulate(driving.default_scenario(), [50, 50], rng=np.random.default_rng(driving.DEFAULT_SEED))
    assert not np.allclose(a[0].observations, shipped[0].observations)
    with pytest.raises(ValueError, match="count"):
        driving.extra_demonstrations(-1)


def test_new_counts_are_added_and_the_intervals_rebuilt():
    base_demos = driving.simulate(driving.default_scenario(), [300] * 2, rng=np.random.default_rng(1))
    model = _true_parameter_model(base_demos)
    extra = driving.extra_demonstrations(4, length=300)
    res = add_demonstrations(model, [d.observations for d in extra], [d.actions for d in extra], name="more")
    # Viterbi under the true modes recovers the simulated ones (well separated AR modes)
    agree = np.mean(np.concatenate([m[1:] == d.modes[1:] for m, d in zip(res.modes, extra)]))
    assert agree > 0.97
    np.testing.assert_array_equal(res.new_counts,
                                  count_transitions(res.modes, [d.actions for d in extra], 4, 3))
    total = recorded_counts(model) + res.new_counts
    np.testing.assert_array_equal(recorded_counts(res.model), total)
    pairs = 2 * 299 + 4 * 299
    est = estimate_transitions(total, 0.01, max_samples=pairs)
    np.testing.assert_allclose(np.stack([m.toarray() for m in res.model.transitions_upper]), est.upper)
    assert res.model.metadata["counted_transitions"] == pairs
    update = res.model.metadata["updates"][-1]
    assert update["series"] == 4 and update["rows"] == 4 * 300 and res.model.name == "more"
    # the first modes of the new series join the initial counts, and b0 is their frequency
    firsts = np.bincount([d.modes[1] for d in base_demos] + [m[1] for m in res.modes], minlength=4)
    assert res.model.metadata["initial_counts"] == firsts.tolist()
    np.testing.assert_array_equal(res.model.initial_belief, firsts / 6)
    # the modes' AR parameters are the model's own
    np.testing.assert_array_equal(res.model.observations.lags, model.observations.lags)
    with pytest.raises(DataError, match="2 series but 1"):
        add_demonstrations(model, [extra[0].observations] * 2, [extra[0].actions])
