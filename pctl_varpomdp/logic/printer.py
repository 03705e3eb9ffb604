"""AST -> JSON-able data (``parse --json``).  The canonical text is :func:`pctl_varpomdp.logic.ast.to_text`."""

from __future__ import annotations

import math
from dataclasses import fields, is_dataclass

from pctl_varpomdp.logic import ast as A
from pctl_varpomdp.logic.ast import to_text


def to_data(node):
    """JSON-able view of an AST node: ``{"node": ClassName, field: value, ...}``.

    Source positions and other ``compare=False`` fields are left out, except
    for :class:`Property`, whose ``line``/``column`` and canonical ``text``
    are included.
    """
    if isinstance(node, (tuple, list)):
        return [to_data(x) for x in node]
    if not is_dataclass(node) or isinstance(node, type):
        if isinstance(node, float) and not math.isfinite(node):
            return str(node)
        return node
    data = {"node": type(node).__name__}
    for f in fields(node):
        if f.compare:
            data[f.name] = to_data(getattr(node, f.name))
    if isinstance(node, A.Property):
        data["text"] = to_text(node.formula)
        data["line"], data["column"] = node.line, node.column
    elif isinstance(node, A.ExpectedValue) and node.text:
        data["text"] = node.text
    return data
