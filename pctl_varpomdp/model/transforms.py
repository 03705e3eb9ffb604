"""Derived models: a ``VarPomdp`` with some fields replaced (``dataclasses.replace``).

Each transform changes only the fields it is about, so a field added to
``VarPomdp`` is carried over without touching this module.
"""

from __future__ import annotations

from dataclasses import replace

from pctl_varpomdp.errors import PctlVarpomdpError
from pctl_varpomdp.model.varpomdp import VarPomdp


def restrict(model: VarPomdp, action: int | str) -> VarPomdp:
    """The model with only ``action`` (an index or a name): the policy "always apply it"."""
    if isinstance(action, str):
        if action not in model.actions:
            raise PctlVarpomdpError(f"restrict: no action {action!r}; the model's actions are "
                                    f"{', '.join(model.actions)}")
        action = model.actions.index(action)
    if not 0 <= action < model.num_actions:
        raise PctlVarpomdpError(f"restrict: action index {action} out of range 0..{model.num_actions - 1}")

    off = [model.states[s] for s in (~model.enabled[:, action]).nonzero()[0][:5].tolist()]
    if off:
        raise PctlVarpomdpError(f"restrict: action {model.actions[action]!r} is not enabled in state(s) "
                                f"{', '.join(off)}, so always applying it is not a policy")

    def pick(mats):
        return None if mats is None else (mats[action],)

    return replace(model, actions=(model.actions[action],), transitions=pick(model.transitions),
                   enabled=None,
                   transitions_lower=pick(model.transitions_lower),
                   transitions_upper=pick(model.transitions_upper),
                   name=f"{model.name}|{model.actions[action]}")


def point_model(model: VarPomdp) -> VarPomdp:
    """The model with its transition intervals removed (as if the point estimates were exact)."""
    return replace(model, transitions_lower=None, transitions_upper=None, delta=None,
                   name=f"{model.name}|point")
