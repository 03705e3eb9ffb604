"""The driver-assistance pipeline of the paper, end to end, as one library call.

:func:`run_demo` does what ``pctl-varpomdp demo`` reports:

1. regenerate the shipped demonstrations (specs/driving/) from the simulator
   :mod:`pctl_varpomdp.examples.driving` with its fixed seed;
2. learn the modes with the BP-AR-HMM (:class:`DemoOptions.learning`);
3. map learned modes to the simulator's labels by majority overlap with the ground-truth modes
   (possible only because the data are simulated; on real data labels come from ``learn --label``);
4. build the interval VAR-POMDP (transitions per action with simultaneous confidence 1 - delta,
   conditional on the segmentation);
5. check the property file on the model, its point estimate and its one-action restrictions
   ("always apply action a");
6. collect the further demonstrations the data projection asks for and check again
   (:mod:`pctl_varpomdp.examples.more_data`).

The result is a :class:`DemoReport`; the CLI prints it (or its :meth:`DemoReport.to_json`).
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from pctl_varpomdp.checking import check_properties
from pctl_varpomdp.errors import PctlVarpomdpError
from pctl_varpomdp.learning.data import Demonstrations, load_demonstrations
from pctl_varpomdp.learning.metrics import contingency, hamming_distance, majority_mapping, map_labels
from pctl_varpomdp.learning.options import LearnOptions
from pctl_varpomdp.learning.pipeline import LearnedModes, fit_sampler, learned_modes, model_from_fit
from pctl_varpomdp.learning.segmentation import make_segmentation, write_segmentation
from pctl_varpomdp.logic import load_properties
from pctl_varpomdp.model.io import save_model, validate_model
from pctl_varpomdp.model.transforms import point_model, restrict
from pctl_varpomdp.model.varpomdp import VarPomdp

from . import driving
from .more_data import MoreData, collect_until_decided

# shorter than `learn`'s defaults so that the whole demo runs in about half a minute on two cores;
# small modes merged, as 20 rows cannot estimate a 6-channel AR(1) mode
DEMO_LEARNING = LearnOptions(order=1, iterations=200, chains=2, min_mode_rows=20, max_time=90.0)


@dataclass(frozen=True)
class DemoOptions:
    """``learning`` settings (their ``seed`` also seeds the checks); ``episodes`` per PBVI policy
    evaluation; ``more_data`` the budget of the more-data loop, as a multiple of the six
    demonstrations (0 or 1: no loop); ``props`` a property file instead of driving.pctl; ``out``
    a folder for the data, the models and the segmentation (None: a temporary one)."""

    learning: LearnOptions = DEMO_LEARNING
    episodes: int = 2000
    more_data: int = 50
    props: str | None = None
    out: str | None = None

    def __post_init__(self):
        if isinstance(self.episodes, bool) or not isinstance(self.episodes, int) or self.episodes < 1:
            raise PctlVarpomdpError(f"episodes must be >= 1, got {self.episodes!r}")
        if isinstance(self.more_data, bool) or not isinstance(self.more_data, int) or self.more_data < 0:
            raise PctlVarpomdpError(f"more_data must be >= 0 (0: no extra demonstrations), got {self.more_data!r}")
        if self.props and not Path(self.props).is_file():
            raise PctlVarpomdpError(f"props {self.props!r}: no such property file")


@dataclass(frozen=True, eq=False)
class DemoReport:
    """Everything the demo found.  ``table`` (K, K_true) row counts of learned against true modes,
    ``mapping`` (K,) the true mode of each learned one (-1: none); ``hamming`` after merging small
    modes, ``hamming_raw`` of the sampler's own segmentation; ``seconds`` per phase."""

    options: DemoOptions
    paths: tuple[Path, ...]
    props_name: str
    demos: Demonstrations
    truth: dict
    fit: object
    modes: LearnedModes
    model: VarPomdp
    table: np.ndarray
    mapping: np.ndarray
    labels: dict
    hamming: float
    hamming_raw: float
    results: list
    point_results: list
    per_action: dict
    more: MoreData | None
    seconds: dict = field(default_factory=dict)

    @property
    def true_num_modes(self) -> int:
        true = [np.where(z >= 0, s["modes"], -1) for z, s in zip(self.modes.segmentations, self.truth["series"])]
        usage = np.bincount(np.concatenate([t[t >= 0] for t in true]), minlength=len(self.truth["modes"]))
        return int((usage > 0).sum())

    def mode_rows(self) -> list[dict]:
        """Per learned mode: its state, the true mode it overlaps most, its rows and that overlap."""
        return [{"state": self.model.states[i], "true_mode": self.truth["modes"][j] if j >= 0 else None,
                 "rows": int(self.table[i].sum()),
                 "overlap": float(self.table[i, j] / max(self.table[i].sum(), 1)) if j >= 0 else 0.0}
                for i, j in enumerate(self.mapping)]

    def to_json(self) -> dict:
        opts, model, modes = self.options, self.model, self.modes
        return {
            "data": {"series": len(self.paths), "rows": self.demos.num_rows, "channels": list(self.demos.channels),
                     "actions": list(model.actions), "seed": self.truth["seed"]},
            "learning": {"num_modes": modes.num_modes, "true_num_modes": self.true_num_modes,
                         "hamming_distance": self.hamming, "sampler_num_modes": modes.raw_num_modes,
                         "sampler_hamming_distance": self.hamming_raw,
                         "min_mode_rows": opts.learning.min_mode_rows, "merged_modes": len(modes.merged),
                         "rows_reassigned": modes.moved_rows, "iterations": opts.learning.iterations,
                         "chains": opts.learning.chains, "seed": opts.learning.seed,
                         "seconds": round(self.seconds["learning"], 2),
                         "sampler_notes": list(getattr(self.fit, "notes_", ())), "modes": self.mode_rows(),
                         "labels": {n: [model.states[i] for i in ids] for n, ids in self.labels.items()},
                         "label_mapping": "majority overlap with the simulator's ground truth"},
            "model": {"states": model.num_states, "actions": list(model.actions), "delta": model.delta,
                      "interval_bound": "beta-binomial mixture confidence sequence (valid at any number of visits), "
                                        "union bound over entries",
                      "guarantee": model.metadata["guarantee"],
                      "initial_belief": {s: float(p) for s, p in zip(model.states, model.initial_belief) if p > 0}},
            "properties": [r.to_json() for r in self.results],
            "point_model": [r.to_json() for r in self.point_results],
            "policies": {a: [r.to_json() for r in rs] for a, rs in self.per_action.items()},
            "more_data": None if self.more is None else self.more.to_json(),
            "seconds": {k: round(v, 2) for k, v in self.seconds.items()},
            "out": opts.out,
        }


def _quiet(message: str) -> None:
    return None


def run_demo(options: DemoOptions = DemoOptions(), *, say: Callable[[str], None] = _quiet,
             progress: bool = False) -> DemoReport:
    """Run the pipeline (see the module doc); ``say`` receives one line per phase, ``progress`` shows
    the sampler's.  A Ctrl-C while sampling raises KeyboardInterrupt (nothing is reported)."""
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="pctl-varpomdp-demo-") as tmp:
        out = Path(options.out) if options.out else Path(tmp)
        data_dir = out / "data"
        try:
            data_dir.mkdir(parents=True, exist_ok=True)
        except OSError as err:  # an existing file on the path, no permission, ...
            raise PctlVarpomdpError(f"out {options.out}: cannot create {data_dir}: {err.strerror}") from None
        paths = tuple(driving.generate_dataset(data_dir))
        pfile = load_properties(options.props or str(data_dir / "driving.pctl"))
        truth = driving.load_truth(data_dir)
        demos = load_demonstrations([str(p) for p in paths], order=options.learning.order, action_column="action")
        say(f"demo: learning modes from {len(paths)} demonstrations ({demos.num_rows} rows, {demos.dim} channels)")
        t0 = time.perf_counter()
        fit = fit_sampler(demos.series, options.learning, progress=progress)
        if getattr(fit, "stopped_by_", None):   # Ctrl-C while sampling: the demo stops (learn would keep the run)
            raise KeyboardInterrupt
        learned = _learned_model(fit, demos, truth, options.learning)
        seconds = {"learning": time.perf_counter() - t0}
        model = learned["model"]
        if options.out:
            save_model(model, out / "model.json")
            write_segmentation(make_segmentation(learned["modes"].segmentations, demos.sources, demos.keys,
                                                 num_modes=model.num_states), out / "segmentation.json")
        say(f"demo: learned {model.num_states} modes in {seconds['learning']:.1f} s; checking "
            f"{len(pfile.properties)} properties on the model, its point estimate and its {model.num_actions} "
            "one-action restrictions")
        settings = {"seed": options.learning.seed, "episodes": options.episodes}
        t1 = time.perf_counter()
        results = check_properties(model, pfile, **settings)
        point_results = check_properties(point_model(model), pfile, **settings)
        per_action = {a: check_properties(restrict(model, i), pfile, **settings) for i, a in enumerate(model.actions)}
        seconds["checking"] = time.perf_counter() - t1
        t2 = time.perf_counter()
        more = None
        if options.more_data > 1:
            say("demo: collecting the further demonstrations the projection asks for")
            more = collect_until_decided(model, results, lambda m: check_properties(m, pfile, **settings),
                                         base_series=len(paths), data_dir=data_dir, seed=driving.DEFAULT_SEED,
                                         max_total=options.more_data, name="driving-learned-more-data")
            if options.out and more.final is not None:
                save_model(more.final.model, out / "model-more-data.json")
        seconds["more_data"] = time.perf_counter() - t2
    seconds["total"] = time.perf_counter() - started
    return DemoReport(options=options, paths=paths, props_name=options.props or "driving.pctl", demos=demos,
                      truth=truth, fit=fit, modes=learned["modes"], model=model, table=learned["table"],
                      mapping=learned["mapping"], labels=learned["labels"], hamming=learned["hamming"],
                      hamming_raw=learned["hamming_raw"], results=results, point_results=point_results,
                      per_action=per_action, more=more, seconds=seconds)


def _learned_model(fit, demos: Demonstrations, truth: dict, learning: LearnOptions) -> dict:
    """Modes after merging, their match with the true modes, the labels that match gives, and the model."""
    raw = [np.asarray(z, dtype=int) for z in fit.segmentation_]
    modes = learned_modes(fit, demos, learning.min_mode_rows)
    learned = modes.segmentations
    true = [np.where(z >= 0, s["modes"], -1) for z, s in zip(learned, truth["series"])]
    table = contingency(true, learned, modes.num_modes, len(truth["modes"]))
    mapping = majority_mapping(table)
    labels = map_labels(mapping, truth["modes"], truth["labels"])
    model = model_from_fit(fit, modes, demos, labels=labels, delta=learning.delta, interval=learning.interval,
                           name="driving-learned", min_mode_rows=learning.min_mode_rows,
                           extra_metadata={"label_mapping": "majority overlap with the simulator's ground truth",
                                           "iterations": learning.iterations, "chains": learning.chains,
                                           "seed": learning.seed})
    validate_model(model)
    return {"modes": modes, "table": table, "mapping": mapping, "labels": labels, "model": model,
            "hamming": float(hamming_distance(true, learned)), "hamming_raw": float(hamming_distance(true, raw))}
