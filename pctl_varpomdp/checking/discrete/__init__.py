"""Certified brackets for discrete-observation POMDPs, as plain functions on arrays.

Shapes (A actions, S states, Z observations): transitions ``T`` (A, S, S) with
``T[a, s, s']``, observation matrix ``O`` (S, Z) with ``O[s', z]`` the probability of
seeing ``z`` on entering ``s'``, ``enabled`` (S, A) bool, initial distribution ``b0`` (S,),
until partition masks ``yes`` / ``no`` (S,).  The observation of the initial state is seen at
step 0.  See :mod:`.until` for the brackets and what each bound is.
"""
