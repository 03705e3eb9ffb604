"""The model builder the discrete-POMDP tests share: arrays of :func:`tests.oracles.dpomdp_tree.random_pomdp`
(or written by hand) as a :class:`~pctl_varpomdp.model.VarPomdp` with discrete observations."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from pctl_varpomdp.model import DiscreteObservations, VarPomdp


def discrete_pomdp(T, O, en, b0, yes, no) -> VarPomdp:
    """``T`` (A, S, S) transitions, ``O`` (S, Z) observation probabilities, ``en`` (S, A) enabled
    actions, ``b0`` (S,), ``yes`` / ``no`` (S,) the labels ``goal`` / ``bad``."""
    S, A = T.shape[1], T.shape[0]
    mats = [sp.csr_array(T[a] * en[:, a][:, None]) for a in range(A)]
    return VarPomdp(tuple(f"s{i}" for i in range(S)), tuple(f"a{i}" for i in range(A)), mats,
                    {"goal": np.asarray(yes, bool), "bad": np.asarray(no, bool)}, np.asarray(b0, float),
                    observations=DiscreteObservations(tuple(f"z{i}" for i in range(O.shape[1])), sp.csr_array(O)),
                    enabled=en)
