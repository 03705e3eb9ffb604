"""Cross-check against Storm on PRISM benchmark models nobody here wrote (needs stormpy).

    python benchmarks/storm_crosscheck.py [--out tests/model/storm] [--only die,coin2-2]

For each model of the PRISM benchmark suite shipped with stormpy (``stormpy.examples``):

1. Storm builds it from the PRISM source with exact (rational) arithmetic and exports
   it to DRN (``@value_type: rational``: probabilities are fractions p/q);
2. Storm reads that DRN back exactly (``build_model_from_drn[stormpy.Rational]``) and
   checks each property with its exact engine: the reference value is a rational;
3. pctl_varpomdp loads the same DRN and checks the same property (floating point);
4. Storm reads the DRN that ``save_model`` writes back (doubles) and checks it again:
   the writer's output means the same model to Storm (largest difference printed).

Writes ``<out>/<model>.drn`` and ``<out>/reference.json`` (Storm's exact values as
fractions and floats, sizes) for the test suite, which then needs no stormpy, and
prints the table of docs/storm.md (model, states, transitions, property, Storm's exact
value, ours, |diff|, our time).  Not part of the package; stormpy is optional.
"""

from __future__ import annotations

from timing import pin_blas_threads

pin_blas_threads()

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from fractions import Fraction  # noqa: E402
from pathlib import Path  # noqa: E402

import stormpy  # noqa: E402
import stormpy.io  # noqa: E402
import stormpy.pomdp  # noqa: E402
import stormpy.examples.files as files  # noqa: E402

from pctl_varpomdp import check, load_model, save_model  # noqa: E402

EX = Path(files.testfile_dir)

# (name, PRISM file, constants, properties); labels only (a DRN file keeps labels, not variables)
MODELS = [
    ("die", "dtmc/die.pm", "", ['P=? [ F "six" ]', 'P=? [ F<=3 "done" ]', 'P=? [ !"one" U<=5 "done" ]']),
    ("brp-16-2", "dtmc/brp-16-2.pm", "", ['P=? [ F "target" ]', 'P=? [ F<=60 "target" ]']),
    ("leader-3-5", "dtmc/leader-3-5.pm", "", ['P=? [ F "elected" ]', 'P=? [ F<=4 "elected" ]']),
    ("nand-5-2", "dtmc/nand-5-2.pm", "", ['P=? [ F "target" ]', 'P=? [ F "end" & !"target" ]']),
    ("coin2-2", "mdp/coin2-2.nm", "",
     ['Pmin=? [ F "finished" & "all_coins_equal_1" ]', 'Pmax=? [ F "finished" & !"agree" ]',
      'Pmin=? [ F<=30 "finished" ]', 'Pmax=? [ F<=30 "finished" ]']),
    ("two_dice", "mdp/two_dice.nm", "", ['Pmin=? [ F "two" ]', 'Pmax=? [ F "seven" ]', 'Pmin=? [ F<=6 "done" ]']),
    ("csma2-2", "mdp/csma2-2.nm", "",
     ['Pmin=? [ F "all_delivered" ]', 'Pmax=? [ F "collision_max_backoff" ]',
      'Pmin=? [ !"collision_max_backoff" U<=60 "one_delivered" ]']),
    ("leader3", "mdp/leader3.nm", "", ['Pmin=? [ F "elected" ]', 'Pmin=? [ F<=20 "elected" ]']),
    ("firewire-3", "mdp/firewire.nm", "delay=3,fast=0.5",
     ['Pmin=? [ F<=200 "elected" ]', 'Pmax=? [ F<=100 "elected" ]']),
    # POMDPs: Storm's exact values of the underlying MDP (observations ignored); ours on the same view
    ("maze_2", "pomdp/maze_2.prism", "", ['Pmax=? [ !"bad" U "goal" ]', 'Pmax=? [ F<=5 "goal" ]']),
    ("3x3grid", "pomdp/3x3grid.prism", "", ['Pmax=? [ F<=3 "goal" ]', 'Pmax=? [ F<=2 "goal" ]']),
]


def build_exact(prism_path: Path, constants: str, props: list[str]):
    """Storm's exact (rational) sparse model of a PRISM file, with every label."""
    program = stormpy.parse_prism_program(str(prism_path))
    if constants:
        program, _ = stormpy.instantiate_constants(program, constants)
    if str(program.model_type).endswith("POMDP"):
        # POMDPs need choice labels (Storm derives the options from the properties) and its canonic form
        properties = stormpy.parse_properties(";".join(props), program)
        model = stormpy.build_model[stormpy.Rational](program, properties)
        return stormpy.pomdp.make_canonic(model)
    return stormpy.build_model[stormpy.Rational](program)


def storm_exact(drn: Path, formula: str) -> Fraction:
    model = stormpy.build_model_from_drn[stormpy.Rational](str(drn))
    prop = stormpy.parse_properties(formula)[0]
    result = stormpy.model_checking(model, prop, only_initial_states=True,
                                    force_fully_observable=model.is_partially_observable)
    inits = list(model.initial_states)
    values = {Fraction(str(result.get_value(s))) for s in inits}
    if len(values) != 1:
        raise SystemExit(f"{drn.name}: several initial states with different values {values}")
    return values.pop()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="tests/model/storm", help="where the DRN files and reference.json go")
    ap.add_argument("--only", default="", help="comma-separated model names")
    ap.add_argument("--max-bytes", type=int, default=400_000, help="skip models whose DRN is larger")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    only = set(filter(None, args.only.split(",")))
    reference = {}
    rows = []
    warm = True  # the first check pays for imports and the parser: keep it out of the timings
    rewritten = 0.0  # Storm's value on our save_model output against its value on its own export
    for name, rel, constants, props in MODELS:
        if only and name not in only:
            continue
        model = build_exact(EX / rel, constants, props)
        drn = out / f"{name}.drn"
        stormpy.io.export_to_drn(model, str(drn))
        size = drn.stat().st_size
        if size > args.max_bytes:
            print(f"{name}: DRN is {size / 1e3:.0f} kB > --max-bytes, skipped")
            drn.unlink()
            continue
        ours_model = load_model(drn)
        if ours_model.is_discrete_pomdp:  # the same fully observable view as Storm's
            ours_model = dataclasses.replace(ours_model, observations=None)
        entry = {"source": f"stormpy examples {rel}" + (f" with {constants}" if constants else ""),
                 "type": str(model.model_type).split(".")[-1], "states": model.nr_states,
                 "transitions": model.nr_transitions, "properties": []}
        if warm:
            check(ours_model, props[0])
            warm = False
        for formula in props:
            exact = storm_exact(drn, formula)
            t = time.perf_counter()
            res = check(ours_model, formula)
            ours_time = time.perf_counter() - t
            if res.error is not None:
                raise SystemExit(f"{name} {formula}: {res.error}")
            ours = res.estimate
            diff = abs(ours - float(exact))
            entry["properties"].append({"formula": formula, "storm_exact": f"{exact.numerator}/{exact.denominator}",
                                        "storm_float": float(exact)})
            rows.append((name, model.nr_states, model.nr_transitions, formula, float(exact), ours, diff, ours_time))
        reference[name] = entry
        ours_drn = Path(tempfile.mkdtemp()) / f"{name}.drn"
        save_model(load_model(drn), ours_drn)
        for p in entry["properties"]:
            rewritten = max(rewritten, abs(float(storm_exact(ours_drn, p["formula"])) - p["storm_float"]))
    (out / "reference.json").write_text(json.dumps(reference, indent=1) + "\n")
    print("| model | states | transitions | property | Storm (exact) | ours | abs diff | our time |")
    print("|---|---|---|---|---|---|---|---|")
    for name, n, m, formula, exact, ours, diff, secs in rows:
        print(f"| {name} | {n} | {m} | `{formula}` | {exact:.12g} | {ours:.12g} | {diff:.1e} | {secs * 1e3:.0f} ms |")
    worst = max((r[6] for r in rows), default=0.0)
    print(f"\nlargest |diff| {worst:.2e} over {len(rows)} properties")
    print(f"Storm on the DRN written by save_model: largest |diff| to its own export {rewritten:.2e}")


if __name__ == "__main__":
    main()
