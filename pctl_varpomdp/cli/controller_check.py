"""`check MODEL PROPS --controller CONTROLLER.json`: each property's value under a given controller.

A thin layer over :func:`pctl_varpomdp.controller.check_controller`; an error in one property becomes
that property's error entry, as in ``check``.
"""

from __future__ import annotations

import dataclasses


def check_with_controller(path: str, model, pfile, options, constants):
    from pctl_varpomdp.checking.result import CheckResult
    from pctl_varpomdp.controller import check_controller, read_controller
    from pctl_varpomdp.errors import PctlVarpomdpError
    from pctl_varpomdp.logic import constant_values, resolve

    spec = read_controller(path)
    values = dict(constant_values(pfile, constants))
    results = []
    for prop in pfile.properties:
        try:
            res = check_controller(model, spec, resolve(prop.formula, values), options, name=prop.name, label=path)
            res = dataclasses.replace(res, formula=str(prop.formula))
        except PctlVarpomdpError as err:
            res = CheckResult(name=prop.name, formula=str(prop.formula), error=str(err), method="error")
        results.append(res)
    return results
