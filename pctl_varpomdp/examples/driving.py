"""Driver-assistance simulator after the paper's §III example.

A human driver switches between four driving modes; a driver-assistance robot
applies one of three actions that change the mode transition probabilities.
Markers on the left hand, the right hand and the steering wheel are observed
in the plane (6 channels: ``lh_x, lh_y, rh_x, rh_y, wheel_x, wheel_y``), each
mode moving them with its own AR(1) dynamics
``o_t = A_k o_{t-1} + c_k + e_t``, ``e_t ~ N(0, Sigma_k)``, around its own
resting pose ``mu_k`` (``c_k = (I - A_k) mu_k``).

Timeline (as in the model, docs/semantics.md): the action of row t moves the mode
``z_t -> z_{t+1}``; row t+1's observation is emitted by ``z_{t+1}``.

Modes (index: name, labels):

* 0 ``normal_driving`` — on_lane; hands at ten-to-two, small fast-decaying noise;
* 1 ``turn_right`` — on_lane; wheel rotated clockwise, slow dynamics;
* 2 ``turn_left`` — on_lane; wheel rotated anticlockwise, slow dynamics;
* 3 ``off_lane`` — the car has left the lane; jerky oscillating corrections.

Actions: ``none``; ``no_right_turn`` (an instruction: fewer and shorter right
turns, which are the risky ones); ``steering_torque`` (more torque: fewer
departures from the lane and faster recovery).
"""

from __future__ import annotations

import argparse
import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pctl_varpomdp._atomic import atomic_open, atomic_write_text

DEFAULT_SEED = 20190801
DEFAULT_LENGTHS = (400, 400, 400, 400, 400, 400)
CHANNELS = ("lh_x", "lh_y", "rh_x", "rh_y", "wheel_x", "wheel_y")
BEHAVIOURS = ("normal_driving", "turn_right", "turn_left", "off_lane")
ACTIONS = ("none", "no_right_turn", "steering_torque")
LABELS = {
    "on_lane": ("normal_driving", "turn_right", "turn_left"),
    "off_lane": ("off_lane",),
    "normal_driving": ("normal_driving",),
    "turn_right": ("turn_right",),
    "turn_left": ("turn_left",),
}


# The properties `pctl-varpomdp demo` checks on the learned model (also shipped as
# specs/driving/driving.pctl). Labels come from the ground-truth mapping of learned modes.
DRIVING_PCTL = """\
// Driver-assistance properties (paper Sec. III) for the model learned by `pctl-varpomdp demo`.
// States are learned modes m0, m1, ...; the labels "on_lane", "off_lane", "normal_driving",
// "turn_right", "turn_left" are attached to learned modes by majority overlap with the
// simulator's ground truth. A P-bound quantifies over every assistance policy (every
// observation-based choice among none / no_right_turn / steering_torque): P<=p bounds the
// worst policy, P>=p the best one. The demo also checks this file on the point estimate
// and on one-action restrictions of the model ("always apply action a").
const int H = 10;

// Safety (the paper's kind of specification): whatever the assistance does, the car
// leaves the lane within H steps with probability at most 0.05.
"off_lane_rare": P<=0.05 [ F<=H "off_lane" ];

// Safety, weaker: ... at most 0.7.
"off_lane_bounded": P<=0.7 [ F<=H "off_lane" ];

// Safety in between: ... at most 0.2. Six demonstrations leave it undecided; the demo
// projects how much more data would decide it, collects that much and checks again.
"off_lane_moderate": P<=0.2 [ F<=H "off_lane" ];

// Safety as an invariant: under every policy the car stays on the lane for H steps
// with probability at least 0.3.
"stay_on_lane": P>=0.3 [ G<=H "on_lane" ];

// Reachability: under every policy the driver starts a turn within H steps with
// probability at least 0.5.
"turn_likely": P>=0.5 [ F<=H ("turn_right" | "turn_left") ];

// The questions behind a choice of assistance: the worst and the best probability,
// over policies, of leaving the lane within H steps.
"off_lane_worst": Pmax=? [ F<=H "off_lane" ];
"off_lane_best": Pmin=? [ F<=H "off_lane" ];
"""


def _rot(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def _pose(angle: float, shift=(0.0, 0.0)) -> np.ndarray:
    """Markers of a wheel turned by ``angle`` (rad, anticlockwise), flattened (6,)."""
    rest = np.array([[-0.35, 0.10], [0.35, 0.10], [0.0, 0.40]])
    return (rest @ _rot(angle).T + np.asarray(shift)).ravel()


def _dynamics(decay: float, spin: float) -> np.ndarray:
    """(6, 6) block-diagonal AR(1) matrix: each marker decays and rotates by ``spin``."""
    return np.kron(np.eye(3), decay * _rot(spin))


def _transitions() -> np.ndarray:
    """(A, K, K) true transition probabilities; rows: from-mode."""
    none = [[0.950, 0.020, 0.020, 0.010],
            [0.060, 0.920, 0.000, 0.020],
            [0.060, 0.000, 0.930, 0.010],
            [0.080, 0.000, 0.000, 0.920]]
    no_right = [[0.970, 0.005, 0.020, 0.005],
                [0.120, 0.870, 0.000, 0.010],
                [0.060, 0.000, 0.930, 0.010],
                [0.080, 0.000, 0.000, 0.920]]
    torque = [[0.960, 0.018, 0.020, 0.002],
              [0.070, 0.925, 0.000, 0.005],
              [0.070, 0.000, 0.928, 0.002],
              [0.200, 0.000, 0.000, 0.800]]
    return np.array([none, no_right, torque])


@dataclass(frozen=True, eq=False)
class DrivingScenario:
    """Ground-truth parameters: ``lags`` (K, 6, 6), ``offsets`` (K, 6), ``covs`` (K, 6, 6),
    ``transitions`` (A, K, K), ``start`` (K,) initial mode distribution,
    ``action_block`` (min, max) rows an action is held for in a demonstration."""

    lags: np.ndarray
    offsets: np.ndarray
    covs: np.ndarray
    transitions: np.ndarray
    start: np.ndarray
    action_block: tuple[int, int] = (10, 40)
    modes: tuple[str, ...] = BEHAVIOURS
    actions: tuple[str, ...] = ACTIONS
    channels: tuple[str, ...] = CHANNELS
    labels: dict = field(default_factory=lambda: {k: list(v) for k, v in LABELS.items()})

    @property
    def means(self) -> np.ndarray:
        """(K, 6) stationary means ``(I - A_k)^{-1} c_k``."""
        eye = np.eye(self.offsets.shape[1])
        return np.linalg.solve(eye - self.lags, self.offsets[..., None])[..., 0]


def default_scenario() -> DrivingScenario:
    """The scenario behind the shipped demonstrations (specs/driving/)."""
    means = np.stack([
        _pose(0.0),
        _pose(-np.pi / 4),
        _pose(np.pi / 4),
        _pose(0.15, shift=(0.12, -0.10)),
    ])
    lags = np.stack([
        _dynamics(0.60, 0.0),
        _dynamics(0.90, -0.05),
        _dynamics(0.90, 0.05),
        _dynamics(0.75, 0.50),
    ])
    noise = np.array([0.015, 0.02, 0.02, 0.05])
    covs = noise[:, None, None] ** 2 * np.eye(6)
    offsets = np.einsum("kij,kj->ki", np.eye(6) - lags, means)
    start = np.array([1.0, 0.0, 0.0, 0.0])
    return DrivingScenario(lags=lags, offsets=offsets, covs=covs,
                           transitions=_transitions(), start=start)


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One simulated series: ``observations`` (T, 6), ``actions`` (T,) int, ``modes`` (T,) int."""

    observations: np.ndarray
    actions: np.ndarray
    modes: np.ndarray


def _action_sequence(length: int, scenario: DrivingScenario, rng: np.random.Generator) -> np.ndarray:
    low, high = scenario.action_block
    blocks = rng.integers(low, high + 1, size=length // low + 1)
    choice = rng.integers(0, len(scenario.actions), size=blocks.size)
    return np.repeat(choice, blocks)[:length]


def simulate(scenario: DrivingScenario, lengths=DEFAULT_LENGTHS, *,
             rng: np.random.Generator) -> list[Demonstration]:
    """Simulate one demonstration per entry of ``lengths`` (rows).

    Row 0 starts at the resting pose of its mode plus noise. Actions are held for
    random blocks of ``scenario.action_block`` rows, chosen uniformly (the
    demonstrator's policy ignores the mode, so every action is seen in every mode).
    """
    num_modes, dim = scenario.offsets.shape
    demos = []
    chol = np.linalg.cholesky(scenario.covs)
    for length in lengths:
        actions = _action_sequence(int(length), scenario, rng)
        modes = np.empty(length, dtype=int)
        modes[0] = rng.choice(num_modes, p=scenario.start)
        uniforms = rng.random(length)
        for t in range(length - 1):
            cdf = np.cumsum(scenario.transitions[actions[t], modes[t]])
            modes[t + 1] = min(int(np.searchsorted(cdf, uniforms[t], side="right")), num_modes - 1)
        # noise drawn for all rows at once; einsum (not BLAS) keeps the data bit-reproducible
        noise = np.einsum("tij,tj->ti", chol[modes], rng.standard_normal((length, dim)))
        obs = np.empty((length, dim))
        obs[0] = scenario.means[modes[0]] + noise[0]
        for t in range(1, length):
            k = modes[t]
            obs[t] = np.einsum("ij,j->i", scenario.lags[k], obs[t - 1]) + scenario.offsets[k] + noise[t]
        demos.append(Demonstration(observations=obs, actions=actions, modes=modes))
    return demos


def write_demonstrations(demos: list[Demonstration], directory, scenario: DrivingScenario | None = None,
                         *, seed: int | None = None, prefix: str = "demo") -> list[Path]:
    """Write ``<prefix>_NN.csv`` (header, 6 channels, an ``action`` column of names),
    ``truth.json`` (true mode index per row, mode names, label mapping) and
    ``driving.pctl`` (the demo's properties) into ``directory``."""
    scenario = scenario or default_scenario()
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    truth_series = []
    for i, demo in enumerate(demos, start=1):
        path = directory / f"{prefix}_{i:02d}.csv"
        with atomic_open(path, "w", newline="") as fh:
            writer = csv.writer(fh, lineterminator="\n")
            writer.writerow(list(scenario.channels) + ["action"])
            names = np.asarray(scenario.actions)[demo.actions]
            for row, action in zip(demo.observations, names):
                writer.writerow([f"{v:.6f}" for v in row] + [action])
        paths.append(path)
        truth_series.append({"file": path.name, "modes": demo.modes.tolist()})
    truth = {
        "description": "ground truth of the simulated driver-assistance demonstrations",
        "seed": seed,
        "modes": list(scenario.modes),
        "actions": list(scenario.actions),
        "labels": {k: list(v) for k, v in scenario.labels.items()},
        "series": truth_series,
    }
    # one line per series keeps the file small and readable
    head = {k: v for k, v in truth.items() if k != "series"}
    body = ",\n  ".join(json.dumps(entry) for entry in truth_series)
    text = json.dumps(head, indent=1)[:-2] + ',\n "series": [\n  ' + body + "\n ]\n}\n"
    atomic_write_text(directory / "truth.json", text)
    atomic_write_text(directory / "driving.pctl", DRIVING_PCTL)
    return paths


def generate_dataset(directory, *, seed: int = DEFAULT_SEED, lengths=DEFAULT_LENGTHS) -> list[Path]:
    """Deterministically regenerate the shipped data set (CSVs, truth.json, driving.pctl) in ``directory``."""
    scenario = default_scenario()
    demos = simulate(scenario, lengths, rng=np.random.default_rng(seed))
    return write_demonstrations(demos, directory, scenario, seed=seed)


def extra_demonstrations(count: int, *, seed: int = DEFAULT_SEED, batch: int = 0,
                         length: int = DEFAULT_LENGTHS[0]) -> list[Demonstration]:
    """``count`` further demonstrations of the shipped scenario (``length`` rows each). Batch ``b`` is
    drawn from child ``b`` of ``SeedSequence(seed)``: independent of the shipped data set (the root
    stream) and of the other batches."""
    if isinstance(count, bool) or int(count) != count or count < 0:
        raise ValueError(f"count must be a non-negative integer, got {count!r}")
    if isinstance(batch, bool) or int(batch) != batch or batch < 0:
        raise ValueError(f"batch must be a non-negative integer, got {batch!r}")
    stream = np.random.SeedSequence(seed).spawn(int(batch) + 1)[int(batch)]
    return simulate(default_scenario(), [int(length)] * int(count), rng=np.random.default_rng(stream))


def load_truth(directory) -> dict:
    """Read ``truth.json``: returns the dict with ``modes`` per series as int arrays (indices into ``modes``)."""
    truth = json.loads((Path(directory) / "truth.json").read_text())
    truth["series"] = [dict(s, modes=np.asarray(s["modes"], dtype=int)) for s in truth["series"]]
    return truth


def main(argv=None) -> int:
    """``python -m pctl_varpomdp.examples.driving OUTDIR [--seed S]``: regenerate the data set."""
    parser = argparse.ArgumentParser(prog="python -m pctl_varpomdp.examples.driving",
                                     description="regenerate the driver-assistance demonstrations")
    parser.add_argument("outdir")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    args = parser.parse_args(argv)
    for path in generate_dataset(args.outdir, seed=args.seed):
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
