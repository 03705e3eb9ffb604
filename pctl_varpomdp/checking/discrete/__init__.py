"""The belief search for models with discrete observations (docs/pomdp-engine.md).

:mod:`.search` brackets ``Pmax`` / ``Pmin`` of an until by an anytime two-sided search on the
belief MDP and hands out its explored graph and plans (:meth:`.search.BeliefSearch.explored`);
:mod:`.grid` is its Freudenthal-grid upper bound.  The checker's entry point is
:mod:`pctl_varpomdp.checking.discrete_pomdp`.
"""
