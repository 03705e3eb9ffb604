"""Graphviz DOT export of a model's transition structure (like the paper's Figures 5 and 6).

:func:`to_graph` builds a :class:`networkx.MultiDiGraph` (nodes = states with
their labels and initial probability, one edge per action and successor with
its probability or interval); :func:`to_dot` serialises it deterministically
(no pydot/pygraphviz needed).  Render with ``dot -Tpng model.dot -o model.png``.
"""

from __future__ import annotations

import networkx as nx
import numpy as np

from ..errors import PctlVarpomdpError
from .varpomdp import VarPomdp

#: Default limit of :func:`to_dot`: beyond it a drawing is unreadable and the export slow (~25 us/edge).
MAX_EDGES = 200_000

__all__ = ["to_graph", "to_dot"]

# colour-blind-safe palette (Okabe-Ito), cycled over actions
_PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442")


def to_graph(model: VarPomdp) -> nx.MultiDiGraph:
    """MultiDiGraph of the transitions.

    Node attributes: ``labels`` (tuple of label names), ``initial`` (b0 mass).
    Edge key = action name; attributes ``action`` (index), ``prob``, and for
    interval models ``lower``/``upper``.  Entries with probability 0 (and
    upper bound 0) are left out.
    """
    graph = nx.MultiDiGraph(name=model.name)
    label_names = sorted(model.labels)
    masks = np.array([model.labels[n] for n in label_names], dtype=bool).reshape(len(label_names), model.num_states)
    for i, state in enumerate(model.states):
        graph.add_node(state, labels=tuple(n for n, m in zip(label_names, masks[:, i]) if m),
                       initial=float(model.initial_belief[i]))

    parts = []
    for a, matrix in enumerate(model.transitions):
        coo_rows = np.repeat(np.arange(model.num_states), np.diff(matrix.indptr))
        prob = matrix.data
        lower = model.transitions_lower[a].data if model.is_interval else prob
        upper = model.transitions_upper[a].data if model.is_interval else prob
        keep = (prob > 0) | (upper > 0)
        parts.append((np.full(keep.sum(), a), coo_rows[keep], matrix.indices[keep], prob[keep], lower[keep], upper[keep]))
    act, src, dst, prob, lower, upper = (np.concatenate(x) for x in zip(*parts))
    order = np.lexsort((dst, act, src))  # by source, then action, then successor
    for j in order:
        attrs = {"action": int(act[j]), "prob": float(prob[j])}
        if model.is_interval:
            attrs.update(lower=float(lower[j]), upper=float(upper[j]))
        graph.add_edge(model.states[src[j]], model.states[dst[j]], key=model.actions[act[j]], **attrs)
    return graph


def _quote(text: str) -> str:
    return '"' + str(text).replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _fmt(x: float, precision: int) -> str:
    return f"{x:.{precision}g}"


def _edge_text(data: dict, precision: int) -> str:
    p = _fmt(data["prob"], precision)
    if "lower" in data and (data["lower"] != data["prob"] or data["upper"] != data["prob"]):
        return f"{p} [{_fmt(data['lower'], precision)}, {_fmt(data['upper'], precision)}]"
    return p


def to_dot(model: VarPomdp, *, merge_actions: bool = False, precision: int = 4, rankdir: str = "LR",
           max_edges: int | None = MAX_EDGES) -> str:
    """DOT text of the transition structure.

    Nodes show the state name and its labels; an arrow from a point node marks
    the initial belief (labelled with the mass unless it is a point mass).
    Edges are ``action: p`` (or ``action: p [lo, hi]`` for interval models),
    one per action, coloured by action; ``merge_actions=True`` draws one edge
    per state pair listing every action, as in the paper's Figure 6.
    Models with more than ``max_edges`` stored transitions are refused
    (PctlVarpomdpError); pass ``max_edges=None`` to export anyway.
    """
    if max_edges is not None and model.num_transitions > max_edges:
        raise PctlVarpomdpError(
            f"DOT export: the model has {model.num_transitions} transitions, more than max_edges={max_edges}; "
            "a drawing that large is unreadable (call to_dot(model, max_edges=None) to export it anyway)")
    graph = to_graph(model)
    colours = {name: _PALETTE[i % len(_PALETTE)] for i, name in enumerate(model.actions)}
    if model.is_fully_observable:
        kind = "fully observable"
    elif model.is_discrete_pomdp:
        kind = f"partially observable, {model.observations.num_observations} discrete observations"
    else:
        kind = f"partially observable, AR order {model.observations.order}, dim {model.observations.dim}"
    title = f"{model.name or 'model'} ({kind}{', interval' if model.is_interval else ''})"

    lines = [
        f"digraph {_quote(model.name or 'model')} {{",
        f"  label={_quote(title)};",
        "  labelloc=t;",
        f"  rankdir={rankdir};",
        '  node [shape=circle, fontname="Helvetica"];',
        '  edge [fontname="Helvetica", fontsize=10];',
    ]
    init = "__init__"
    while init in graph:
        init = "_" + init
    lines.append(f'  {_quote(init)} [shape=point, label=""];')
    for state, data in graph.nodes(data=True):
        text = state + ("\n{" + ", ".join(data["labels"]) + "}" if data["labels"] else "")
        extra = ", peripheries=2" if data["initial"] > 0 else ""
        lines.append(f"  {_quote(state)} [label={_quote(text)}{extra}];")
    for state, data in graph.nodes(data=True):
        if data["initial"] > 0:
            mass = "" if data["initial"] == 1.0 else f" [label={_quote(_fmt(data['initial'], precision))}]"
            lines.append(f"  {_quote(init)} -> {_quote(state)}{mass};")

    if merge_actions:
        pairs: dict[tuple[str, str], list[str]] = {}
        for u, v, key, data in graph.edges(keys=True, data=True):
            pairs.setdefault((u, v), []).append(f"{key}: {_edge_text(data, precision)}")
        for (u, v), texts in pairs.items():
            lines.append(f"  {_quote(u)} -> {_quote(v)} [label={_quote(chr(10).join(texts))}];")
    else:
        for u, v, key, data in graph.edges(keys=True, data=True):
            colour = _quote(colours[key])
            label = _quote(f"{key}: {_edge_text(data, precision)}")
            lines.append(f"  {_quote(u)} -> {_quote(v)} [label={label}, color={colour}, fontcolor={colour}];")
    lines.append("}")
    return "\n".join(lines) + "\n"
