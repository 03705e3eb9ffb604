"""`pctl-varpomdp info MODEL [--json] [--dot [FILE]] [--const N=V]`: validate a model file and summarise it.

Exit status 0 for a valid model, 2 (with every problem listed) otherwise.
"""

from __future__ import annotations

import json
import sys

from pctl_varpomdp.model.formats import listing


def add_arguments(parser) -> None:
    parser.add_argument("model", metavar="MODEL", help=f"model file ({listing()})")
    parser.add_argument("--json", action="store_true",
                        help="print the summary (or the problems) as one JSON object")
    parser.add_argument("--dot", nargs="?", const="-", metavar="FILE",
                        help="write the transition graph in Graphviz DOT to FILE (stdout when FILE is omitted)")
    parser.add_argument("--const", action="append", default=[], metavar="NAME=VAL",
                        help="set an undefined constant of a .prism model; repeatable")


def summary(model, source: str) -> dict:
    """Machine-readable summary of a loaded model."""
    import numpy as np

    obs = model.observations if model.has_var_observations else None
    discrete = model.observations if model.is_discrete_pomdp else None
    return {
        "source": source,
        "valid": True,
        "name": model.name,
        "states": model.num_states,
        "actions": list(model.actions),
        "transitions": model.num_transitions,
        "labels": {k: int(np.count_nonzero(m)) for k, m in model.labels.items()},
        "fully_observable": model.is_fully_observable,
        "observation_dim": None if obs is None else obs.dim,
        "observation_order": None if obs is None else obs.order,
        "shared_lags": None if obs is None else bool(obs.shares_lags),
        "discrete_observations": None if discrete is None else discrete.num_observations,
        "deterministic_observations": None if discrete is None else discrete.deterministic,
        "disabled_pairs": int(np.count_nonzero(~model.enabled)),
        "interval": model.is_interval,
        "delta": model.delta,
        "initial_support": int(np.count_nonzero(model.initial_belief > 0)),
        "notes": list(model.metadata.get("notes", [])) if isinstance(model.metadata.get("notes"), list) else [],
    }


def _text(info: dict, model) -> str:
    import numpy as np

    def plural(n: int, word: str) -> str:
        return f"{n} {word}" + ("" if n == 1 else "s")

    labels = ", ".join(f"{k} ({plural(n, 'state')})" for k, n in info["labels"].items()) or "(none)"
    if info["fully_observable"]:
        kind = "fully observable (" + ("DTMC" if len(info["actions"]) == 1 else "MDP") + ")"
    elif info["discrete_observations"] is not None:
        kind = (f"partially observable: {plural(info['discrete_observations'], 'discrete observation')}"
                + (" (deterministic, one per state)" if info["deterministic_observations"] else ""))
    else:
        kind = (f"partially observable: VAR({info['observation_order']}) observations of dimension "
                f"{info['observation_dim']}" + (", lags shared by all modes" if info["shared_lags"] else ""))
    trans = "interval bounds" if info["interval"] else "point estimates"
    if info["delta"] is not None:
        trans += f" (delta = {info['delta']:g})"
    support = np.flatnonzero(model.initial_belief > 0)
    shown = ", ".join(f"{model.states[s]}: {model.initial_belief[s]:.6g}" for s in support[:5])
    if support.size > 5:
        shown += f", ... ({support.size - 5} more)"
    actions = ", ".join(info["actions"][:10]) + (" ..." if len(info["actions"]) > 10 else "")
    rows = [
        ("model", f"{info['name'] or '(unnamed)'} ({info['source']})"),
        ("states", str(info["states"])),
        ("actions", f"{len(info['actions'])}: {actions}" + (
            f" ({info['disabled_pairs']} state-action pairs disabled)" if info["disabled_pairs"] else "")),
        ("transitions", f"{info['transitions']} stored entries, {trans}"),
        ("labels", labels),
        ("observability", kind),
        ("initial belief", shown),
    ] + [("note", note) for note in info["notes"]]
    return "\n".join(f"{k + ':':<16}{v}" for k, v in rows)


def run(args) -> int:
    from pctl_varpomdp.errors import ModelError
    from pctl_varpomdp.logic import parse_const_options
    from pctl_varpomdp.model.io import load_model

    constants = parse_const_options(args.const)
    try:
        model = load_model(args.model, constants=constants or None)
    except ModelError as err:
        if args.json:
            print(json.dumps({"source": args.model, "valid": False,
                              "problems": [{"path": p, "message": m} for p, m in err.problems]}, indent=2))
        raise
    if args.dot is not None:
        text = _dot(model)
        if args.dot == "-":
            sys.stdout.write(text if text.endswith("\n") else text + "\n")
            return 0
        _write(args.dot, text)
    info = summary(model, args.model)
    print(json.dumps(info, indent=2) if args.json else _text(info, model))
    if args.dot not in (None, "-") and not args.json:
        print(f"{'dot:':<16}wrote {args.dot}")
    return 0


def _dot(model) -> str:
    from pctl_varpomdp.errors import PctlVarpomdpError

    try:
        from pctl_varpomdp.model.dot import to_dot
    except ImportError as err:
        raise PctlVarpomdpError(f"--dot: DOT export is not available ({err})") from None
    return to_dot(model)


def _write(path: str, text: str) -> None:
    from pctl_varpomdp.serialise import write_text

    write_text(path, text, "--dot")
