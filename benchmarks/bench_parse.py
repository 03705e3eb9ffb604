"""Parse throughput of the PCTL language (formulas per second).

    python benchmarks/bench_parse.py [--repeat 7] [--copies 250]

Corpus: 12 typical PRISM-style properties (bounded/unbounded P operators,
queries, constants, nested P, logical combinations).  Two figures, each the
median of ``--repeat`` runs:
  * per call: ``parse(text)`` once per formula;
  * file: ``parse_properties`` on one property file holding the whole corpus.
Target: >= 5000 formulas/s.
"""

from __future__ import annotations

import argparse

from timing import median_time, pin_blas_threads

pin_blas_threads()

from pctl_varpomdp.logic import parse, parse_properties  # noqa: E402

CORPUS = [
    'P<=0.5 [ true U<=4 "Fail" ]',
    'Pmax=? [ F<=H "Fail" ]',
    'Pmin=? [ F<=10 "goal" ]',
    'P<0.01 [ F<=100 "crash" ]',
    'P>=0.99 [ G<=20 !"collision" ]',
    'P>=0.9 [ "safe" U<=K "goal" ]',
    'P=? [ X "init" ]',
    'P>=1-p [ !"crash" W "parked" ]',
    'P<=0.1 [ "a" R<5 "b" ]',
    '"lane_keep": P>=0.95 [ G<=30 ("in_lane" | "changing") ]',
    'P>0 [ F P>=0.5 [ X "goal" ] ]',
    '!"fail" & P<=0.2 [ F<2*H+1 "brake" ] => "ok"',
]


def _median_rate(fn, n_formulas: int, repeat: int) -> tuple[float, float]:
    """Formulas/s at the median time of ``repeat`` runs: (wall clock, process CPU time).

    The CPU-time figure is the one to compare across runs on a shared,
    loaded machine; the wall-clock one is what a user waits.
    """
    timed = median_time(fn, repeat)
    return n_formulas / timed.wall, n_formulas / max(timed.cpu, 1e-9)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--copies", type=int, default=250, help="copies of the corpus per run")
    args = ap.parse_args()

    formulas = CORPUS * args.copies
    # per-call corpus: named properties are a file-level construct
    single = [f.split(": ", 1)[1] if f.startswith('"') else f for f in formulas]
    file_text = "const int H = 4;\nconst int K = 6;\nconst double p = 0.1;\n" + "".join(
        f.replace('"lane_keep": ', "") + ";\n" for f in formulas)

    parse(single[0])  # build the (cached) parser outside the timing
    per_call = _median_rate(lambda: [parse(f) for f in single], len(single), args.repeat)
    whole = _median_rate(lambda: parse_properties(file_text), len(formulas), args.repeat)
    print(f"corpus: {len(CORPUS)} distinct properties x {args.copies} = {len(formulas)} per run, "
          f"median of {args.repeat} runs")
    print("                            wall-clock      CPU time   (formulas/s)")
    print(f"parse() per formula:        {per_call[0]:10.0f}  {per_call[1]:12.0f}")
    print(f"parse_properties() on file: {whole[0]:10.0f}  {whole[1]:12.0f}")
    worst = min(per_call[0], whole[0])
    print(f"target 5000 formulas/s (wall clock): {'met' if worst >= 5000 else 'NOT met'}"
          + ("" if worst >= 5000 or min(per_call[1], whole[1]) < 5000 else " (met in CPU time: machine loaded?)"))


if __name__ == "__main__":
    main()
