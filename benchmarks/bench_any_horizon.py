"""Bounded horizons of any length on the demo's learned VAR POMDP: wall time and bracket against k.

Run:  python benchmarks/bench_any_horizon.py [--model MODEL.json] [--label off_lane] [--runs 3]

Without ``--model`` the model is learned first (``pctl-varpomdp demo --out DIR --more-data 0``, seed 0,
about a minute).  Past 256 steps every side is computed for a prefix that bounds every longer horizon
(docs/semantics.md#certified-bounds), so the time stops growing with k and every such k gets one
bracket.  Times are medians over ``--runs`` of one ``check`` call (BLAS threads pinned to 1).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

from timing import ROOT, median_time, pin_blas_threads

pin_blas_threads()

from pctl_varpomdp.checking import check  # noqa: E402
from pctl_varpomdp.model.io import load_model  # noqa: E402

HORIZONS = (10, 64, 256, 300, 10**6, 10**9)


def demo_model(directory: Path) -> Path:
    subprocess.run([sys.executable, "-m", "pctl_varpomdp.cli", "demo", "--out", str(directory), "--more-data", "0",
                    "--quiet"], check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
    return directory / "model.json"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", type=Path, help="a learned model (default: the demo's, learned now)")
    ap.add_argument("--label", default="off_lane")
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        model = load_model(args.model or demo_model(Path(tmp)))
        print(f"model: {model.name} ({model.num_states} states, {model.num_actions} actions)")
        print("| property | median s | bracket | prefix planned |")
        print("|---|---|---|---|")
        for optimum in ("max", "min"):
            for k in HORIZONS:
                prop = f'P{optimum}=? [ F<={k} "{args.label}" ]'
                timed = median_time(lambda: check(model, prop), args.runs)
                r = timed.result
                print(f"| `{prop}` | {timed.wall:.2f} | [{r.lower:.6g}, {r.upper:.6g}] | "
                      f"{r.details.get('bounded_horizon')} |", flush=True)


if __name__ == "__main__":
    main()
