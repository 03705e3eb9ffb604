"""Certified controllers: synthesise, store, run and re-check the policy behind a bracket
(docs/controllers.md).

One responsibility per module: :mod:`.format` the versioned file, :mod:`.runtime` the numpy-only
runtime a robot loop calls, :mod:`.synthesis` the policy the checker found, :mod:`.evaluation` the
certificate (the bracket of the controller's own value on a model).  Names load on first use, so
importing the runtime never imports the checker.
"""

from __future__ import annotations

from pctl_varpomdp._lazy import lazy_exports

_EXPORTS = {
    "Controller": "pctl_varpomdp.controller.runtime",
    "ControllerError": "pctl_varpomdp.controller.format",
    "ControllerSpec": "pctl_varpomdp.controller.format",
    "Certificate": "pctl_varpomdp.controller.format",
    "read_controller": "pctl_varpomdp.controller.format",
    "synthesize": "pctl_varpomdp.controller.synthesis",
    "SynthesisResult": "pctl_varpomdp.controller.synthesis",
    "certify": "pctl_varpomdp.controller.evaluation",
    "check_controller": "pctl_varpomdp.controller.evaluation",
    "check_controller_properties": "pctl_varpomdp.controller.evaluation",
    "write_controller": "pctl_varpomdp.controller.synthesis",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
