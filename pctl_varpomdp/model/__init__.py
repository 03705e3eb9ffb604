"""VAR-POMDP models: the value type, derived models and the file formats.

The names below load on first use (:mod:`pctl_varpomdp._lazy`), so that numpy-free modules such as
:mod:`.formats` can be imported without numpy.
"""

from pctl_varpomdp._lazy import lazy_exports

_EXPORTS = {
    "DiscreteObservations": "pctl_varpomdp.model.varpomdp",
    "ObservationModel": "pctl_varpomdp.model.varpomdp",
    "VarPomdp": "pctl_varpomdp.model.varpomdp",
    "point_model": "pctl_varpomdp.model.transforms",
    "restrict": "pctl_varpomdp.model.transforms",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
