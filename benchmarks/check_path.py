"""The path a model takes through the package during one check (docs/architecture.md, "The check path").

Run:  python benchmarks/check_path.py [MODEL] [PROPERTY] [--calls]

Defaults: ``specs/paper-example-3d.json`` and ``P<=0.5 [ true U<=4 "Fail" ]`` (seed 0).  During one
``check(model, PROPERTY, seed=0)`` a ``sys.setprofile`` hook records every call of a package function
that receives the model object as an argument (not as ``self``: the model's own properties are not
counted).  A **stop** is a run of consecutive such calls in one file; a **return** is a stop in a file
visited before.  The script prints the number of calls, files, stops and returns, the returns per
file, and with ``--calls`` the sequence of stops (file: functions).  No timing: the figures do not
depend on the load.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

import pctl_varpomdp
from pctl_varpomdp import check, load_model

PACKAGE = str(Path(pctl_varpomdp.__file__).parent)


def trace(model, formula: str) -> list[tuple[str, str]]:
    """(file relative to the package, function) of every package call that receives ``model``."""
    calls: list[tuple[str, str]] = []

    def hook(frame, event, arg):
        if event != "call" or not frame.f_code.co_filename.startswith(PACKAGE):
            return
        code = frame.f_code
        names = code.co_varnames[:code.co_argcount + code.co_kwonlyargcount]
        if any(frame.f_locals.get(n) is model for n in names if n != "self"):
            calls.append((Path(code.co_filename).relative_to(PACKAGE).as_posix(), code.co_name))

    sys.setprofile(hook)
    try:
        check(model, formula, seed=0)
    finally:
        sys.setprofile(None)
    return calls


def stops(calls: list[tuple[str, str]]) -> list[tuple[str, list[str]]]:
    """Runs of consecutive calls in one file: (file, the functions called in that run)."""
    out: list[tuple[str, list[str]]] = []
    for file, func in calls:
        if out and out[-1][0] == file:
            out[-1][1].append(func)
        else:
            out.append((file, [func]))
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", nargs="?", default="specs/paper-example-3d.json")
    ap.add_argument("formula", nargs="?", default='P<=0.5 [ true U<=4 "Fail" ]')
    ap.add_argument("--calls", action="store_true", help="print the sequence of stops")
    args = ap.parse_args(argv)
    model = load_model(args.model)
    calls = trace(model, args.formula)
    runs = stops(calls)
    seen: set[str] = set()
    returns: Counter[str] = Counter()
    for file, _ in runs:
        if file in seen:
            returns[file] += 1
        seen.add(file)
    print(f"{args.model}: {args.formula}")
    print(f"calls {len(calls)}, files {len(seen)}, stops {len(runs)}, returns {sum(returns.values())}")
    print("returns per file:", ", ".join(f"{f} x{n}" for f, n in returns.most_common()) or "none")
    if args.calls:
        for file, funcs in runs:
            print(f"  {file}: {' '.join(funcs)}")


if __name__ == "__main__":
    main()
