"""pctl_varpomdp: learn VAR-POMDPs from demonstrations and check PCTL on them.

Library API (mirrors the CLI)::

    from pctl_varpomdp import check, load_model
    model = load_model("specs/paper-example.json")
    result = check(model, 'P<=0.5 [ true U<=4 "Fail" ]')
    result.verdict, result.lower, result.upper

Every name in ``__all__`` is imported from its submodule on first use, so
``import pctl_varpomdp`` stays cheap (no numpy, scipy or lark until needed).
"""

from __future__ import annotations

from pctl_varpomdp._lazy import lazy_exports

__version__ = "0.1.0"

# name -> submodule that defines it
_EXPORTS = {
    # properties
    "parse": "pctl_varpomdp.logic",
    "parse_properties": "pctl_varpomdp.logic",
    "load_properties": "pctl_varpomdp.logic",
    # models
    "VarPomdp": "pctl_varpomdp.model",
    "ObservationModel": "pctl_varpomdp.model",
    "load_model": "pctl_varpomdp.model.io",
    "save_model": "pctl_varpomdp.model.io",
    "validate_model": "pctl_varpomdp.model.io",
    "model_from_dict": "pctl_varpomdp.model.io",
    "restrict": "pctl_varpomdp.model.transforms",
    "point_model": "pctl_varpomdp.model.transforms",
    # checking
    "check": "pctl_varpomdp.checking",
    "check_properties": "pctl_varpomdp.checking",
    "CheckResult": "pctl_varpomdp.checking",
    "CheckOptions": "pctl_varpomdp.checking",
    "PbviSettings": "pctl_varpomdp.checking",
    "Bracket": "pctl_varpomdp.checking",
    # learning
    "load_demonstrations": "pctl_varpomdp.learning.data",
    "learn": "pctl_varpomdp.learning.pipeline",
    "learn_model": "pctl_varpomdp.learning.pipeline",
    "LearnOptions": "pctl_varpomdp.learning.options",
    "read_segmentation": "pctl_varpomdp.learning.segmentation",
    "write_segmentation": "pctl_varpomdp.learning.segmentation",
    # errors (every user error is a PctlVarpomdpError)
    "PctlVarpomdpError": "pctl_varpomdp.errors",
    "SpecError": "pctl_varpomdp.errors",
    "SpecSyntaxError": "pctl_varpomdp.errors",
    "UnsupportedConstructError": "pctl_varpomdp.errors",
    "ModelError": "pctl_varpomdp.errors",
    "DataError": "pctl_varpomdp.errors",
    "CheckError": "pctl_varpomdp.errors",
    "OptionalDependencyError": "pctl_varpomdp.errors",
    "LabelError": "pctl_varpomdp.errors",
    "OptionError": "pctl_varpomdp.errors",
    "ConvergenceWarning": "pctl_varpomdp.errors",
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
