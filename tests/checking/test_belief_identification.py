"""A belief sent to an existing node of the belief search is bounded by that node's value, never
equated with it: beliefs that agree to 12 decimals still have different futures (the issue-19
model gives one of them mass 4e-13 on a state the other cannot reach)."""

from fractions import Fraction

import numpy as np
from hypothesis import given, settings, strategies as st

from pctl_varpomdp.checking.discrete.search import identify


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), size=st.integers(2, 6), scale=st.sampled_from([1e-13, 4e-13, 1e-12, 1e-9]))
def test_identification_bounds_every_linear_value(seed, size, scale):
    rng = np.random.default_rng(seed)
    rep = rng.dirichlet(np.ones(size))
    b = rep + scale * rng.standard_normal(size)
    b = np.abs(b) / np.abs(b).sum()
    corners = rng.uniform(0.5, 1.0, size)                  # an upper bound of the value at each state
    phi, kappa = identify(b, rep, corners)
    F = lambda v: [Fraction(float(x)) for x in v]        # noqa: E731  (exact check of the float claim)
    for alpha in (rng.uniform(0, 1, size) * corners, corners, np.zeros(size), np.eye(size)[0] * corners[0]):
        vb = sum(x * y for x, y in zip(F(alpha), F(b)))
        vrep = sum(x * y for x, y in zip(F(alpha), F(rep)))
        assert Fraction(phi) * vrep <= vb + Fraction(1, 10**15)
        assert vb <= Fraction(phi) * vrep + Fraction(kappa) + Fraction(1, 10**15)
