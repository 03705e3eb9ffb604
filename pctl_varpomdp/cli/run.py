"""`pctl-varpomdp run CONTROLLER.json DATA.csv --out STEPS.csv|STEPS.json`: replay recorded observations.

A thin layer over :func:`pctl_varpomdp.controller.replay.replay`.  VAR controllers read DATA with the
project's data loader (the first r rows are the initial history); discrete and fully observable ones
read one observation (state) name per row, from the column ``observation`` (``state``) or the only one.
"""

from __future__ import annotations


def add_arguments(parser) -> None:
    parser.add_argument("controller", metavar="CONTROLLER.json", help="a controller file from `synthesize`")
    parser.add_argument("data", metavar="DATA.csv", help="recorded observations, one row per step")
    parser.add_argument("--out", required=True, metavar="STEPS.csv|STEPS.json",
                        help="per-step actions and beliefs (.csv or .json)")
    parser.add_argument("--action-column", metavar="NAME",
                        help="VAR data: a column to leave out of the observations (e.g. the recorded actions)")


def run(args) -> int:
    from pctl_varpomdp.controller.replay import read_names, replay, steps_csv, steps_json
    from pctl_varpomdp.controller.runtime import Controller
    from pctl_varpomdp.errors import PctlVarpomdpError
    from pctl_varpomdp.learning.data import load_demonstrations
    from pctl_varpomdp.serialise import check_writable, write_text

    if not args.out.endswith((".csv", ".json")):
        raise PctlVarpomdpError(f"--out {args.out!r}: name a .csv or a .json file")
    check_writable(args.out, "--out")
    controller = Controller.load(args.controller)
    spec = controller.spec
    if spec.kind == "var":
        demo = load_demonstrations([args.data], order=spec.initial_history.shape[0],
                                   action_column=args.action_column, drop_constant=False)
        if len(demo.series) != 1:
            raise PctlVarpomdpError(f"{args.data}: holds {len(demo.series)} series; run replays one (split the file)")
        data = demo.series[0]
    else:
        data = read_names(args.data, "observation" if spec.kind == "discrete" else "state")
    steps, final = replay(controller, data)
    text = (steps_json(steps, final, spec.states, args.controller) if args.out.endswith(".json")
            else steps_csv(steps, final, spec.states))
    write_text(args.out, text, "--out")
    horizon = f"horizon {spec.horizon}" if spec.horizon else "memoryless"
    print(f"replayed {len(steps)} steps of {args.data} ({horizon}); wrote {args.out}")
    return 0
