"""VAR-POMDP models: the value type, derived models and the file formats."""

from .transforms import point_model, restrict
from .varpomdp import DiscreteObservations, ObservationModel, VarPomdp

__all__ = ["DiscreteObservations", "ObservationModel", "VarPomdp", "point_model", "restrict"]
