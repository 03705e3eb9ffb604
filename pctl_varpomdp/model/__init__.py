"""VAR-POMDP models: the value type and its file formats."""

from .varpomdp import ObservationModel, VarPomdp

__all__ = ["ObservationModel", "VarPomdp"]
