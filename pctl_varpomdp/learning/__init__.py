"""Learning VAR-POMDPs from demonstrations (docs/learning.md).

Pipeline: :func:`load_demonstrations` (CSV/npz) -> ``BpArHmm(...).fit(series)``
(modes and segmentation) -> :func:`build_model` (interval transitions per
action, labels, initial belief/history) -> ``pctl_varpomdp.model.io.save_model``;
:func:`learn` / :func:`learn_model` (:mod:`.pipeline`) run all of it in one call.
Names are imported lazily so that ``import pctl_varpomdp.learning`` stays cheap.
"""

from __future__ import annotations

from pctl_varpomdp._lazy import lazy_exports

_EXPORTS = {
    "BpArHmm": "pctl_varpomdp.learning.bparhmm",
    "LearnOptions": "pctl_varpomdp.learning.options",
    "SamplerOptions": "pctl_varpomdp.learning.options",
    "learn": "pctl_varpomdp.learning.pipeline",
    "learn_model": "pctl_varpomdp.learning.pipeline",
    "hamming_distance": "pctl_varpomdp.learning.metrics",
    "num_modes": "pctl_varpomdp.learning.metrics",
    "Demonstrations": "pctl_varpomdp.learning.data",
    "load_demonstrations": "pctl_varpomdp.learning.data",
    "TransitionEstimate": "pctl_varpomdp.model.intervals",
    "count_transitions": "pctl_varpomdp.model.intervals",
    "estimate_transitions": "pctl_varpomdp.model.intervals",
    "build_model": "pctl_varpomdp.learning.build",
    "Segmentation": "pctl_varpomdp.learning.segmentation",
    "make_segmentation": "pctl_varpomdp.learning.segmentation",
    "read_segmentation": "pctl_varpomdp.learning.segmentation",
    "write_segmentation": "pctl_varpomdp.learning.segmentation",
    "segment_series": "pctl_varpomdp.learning.segment",
    "segment_demonstrations": "pctl_varpomdp.learning.segment",
    "load_for_model": "pctl_varpomdp.learning.segment",
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
