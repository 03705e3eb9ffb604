"""VAR-POMDP models: the value type, derived models and the file formats."""

from .transforms import point_model, restrict
from .varpomdp import ObservationModel, VarPomdp

__all__ = ["ObservationModel", "VarPomdp", "point_model", "restrict"]
