"""The layers of docs/architecture.md, checked on the static import graph of the package.

Every module is parsed (not imported), function-level imports included and imports under
``if TYPE_CHECKING:`` left out (they never run).  Rules: ``checking/`` imports nothing from
``learning/``; no module imports a private module (``_name``) of a package it is not inside, nor a
private name from another module; ``logic/`` has no import cycle; a function-level import outside
``cli/`` says why on its line (an optional extra, or start-up time).  ``cli/`` defers its imports
for start-up time as a rule (tests/cli/test_cli_startup.py checks the effect).
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import networkx as nx
import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "pctl_varpomdp"


@dataclass(frozen=True)
class Edge:
    source: str         # importing module, dotted
    target: str         # imported project module, dotted
    name: str | None    # the imported name (``from target import name``), else None
    line: int
    in_function: bool
    text: str           # the source line


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in PACKAGE.rglob("*.py")}


def _project_module(dotted: str) -> str | None:
    while dotted:
        if dotted in MODULES:
            return dotted
        dotted = dotted.rpartition(".")[0]
    return None


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or \
        (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _from_module(node: ast.ImportFrom, package: str) -> str:
    """The absolute module of ``from ... import`` in ``package`` (relative imports resolved)."""
    base = node.module or ""
    if not node.level:
        return base
    parts = package.split(".")[: len(package.split(".")) - node.level + 1]
    return ".".join(parts + ([base] if base else []))


def _edges(module: str, path: Path) -> list[Edge]:
    source = path.read_text()
    lines = source.splitlines()
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out: list[Edge] = []

    def add(target_dotted: str, name: str | None, node, in_function: bool):
        target = _project_module(target_dotted)
        if target is not None:
            out.append(Edge(module, target, name, node.lineno, in_function, lines[node.lineno - 1]))

    def visit(node, in_function: bool):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                for other in child.orelse:
                    visit(other, in_function)
                continue
            if isinstance(child, ast.Import):
                for alias in child.names:
                    add(alias.name, None, child, in_function)
            elif isinstance(child, ast.ImportFrom):
                base = _from_module(child, package)
                for alias in child.names:
                    submodule = f"{base}.{alias.name}"
                    if submodule in MODULES:          # ``from pkg import module``
                        add(submodule, None, child, in_function)
                    else:
                        add(base, alias.name, child, in_function)
            visit(child, in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))

    visit(ast.parse(source), False)
    return out


EDGES = [edge for module, path in sorted(MODULES.items()) for edge in _edges(module, path)]


def _where(edge: Edge) -> str:
    return f"{edge.source} line {edge.line}: {edge.text.strip()}"


def _inside(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def test_the_graph_is_read():
    # a parser that found nothing would pass every rule below
    assert len(MODULES) > 80 and len(EDGES) > 300
    assert any(e.source == "pctl_varpomdp.checking.checker" and e.target == "pctl_varpomdp.checking.pomdp"
               for e in EDGES)


def test_checking_imports_nothing_from_learning():
    bad = [_where(e) for e in EDGES if _inside(e.source, "pctl_varpomdp.checking")
           and _inside(e.target, "pctl_varpomdp.learning")]
    assert not bad, "checking/ must not depend on learning/:\n" + "\n".join(bad)


def test_no_private_module_of_another_package_is_imported():
    bad = []
    for e in EDGES:
        parts = e.target.split(".")
        for i, part in enumerate(parts):
            owner = ".".join(parts[:i])     # a private module belongs to the package that holds it
            if part.startswith("_") and not part.startswith("__") and not _inside(e.source, owner):
                bad.append(_where(e))
    assert not bad, "private modules imported from outside their package:\n" + "\n".join(bad)


def test_no_private_name_is_imported_from_another_module():
    bad = [_where(e) for e in EDGES if e.name and e.name.startswith("_") and not e.name.startswith("__")
           and e.target != e.source]
    assert not bad, "private names imported from another module:\n" + "\n".join(bad)


def _private_attribute_uses(module: str, path: Path) -> list[str]:
    """``alias._name`` where ``alias`` is another project module bound by an import in ``module``:
    the same reach-in as importing ``_name``, only spelled as an attribute."""
    tree = ast.parse(path.read_text())
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    aliases: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.asname and alias.name in MODULES:
                    aliases[alias.asname] = alias.name
        elif isinstance(node, ast.ImportFrom):
            base = _from_module(node, package)
            for alias in node.names:
                if f"{base}.{alias.name}" in MODULES:
                    aliases[alias.asname or alias.name] = f"{base}.{alias.name}"
    return [f"{module} line {node.lineno}: {node.value.id}.{node.attr}" for node in ast.walk(tree)
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
            and aliases.get(node.value.id, module) != module
            and node.attr.startswith("_") and not node.attr.startswith("__")]


def test_no_private_name_of_another_module_is_used_as_an_attribute():
    bad = [use for module, path in sorted(MODULES.items()) for use in _private_attribute_uses(module, path)]
    assert not bad, "private names of another module used through its alias:\n" + "\n".join(bad)


def test_logic_has_no_import_cycle():
    graph = nx.DiGraph((e.source, e.target) for e in EDGES
                       if _inside(e.source, "pctl_varpomdp.logic") and _inside(e.target, "pctl_varpomdp.logic")
                       and e.target != "pctl_varpomdp.logic")     # the package's own re-exports
    cycles = list(nx.simple_cycles(graph))
    assert not cycles, f"import cycles in logic/: {cycles}"


@pytest.mark.parametrize("edge", [e for e in EDGES if e.in_function and not _inside(e.source, "pctl_varpomdp.cli")],
                         ids=lambda e: f"{e.source}:{e.line}")
def test_a_function_level_project_import_says_why(edge):
    assert "#" in edge.text, f"a function-level import needs a one-line reason on its line: {_where(edge)}"


def test_function_level_imports_outside_cli_are_few_and_explained():
    """Third-party imports too: each function-level import outside cli/ carries its reason."""
    unexplained = []
    for module, path in MODULES.items():
        if _inside(module, "pctl_varpomdp.cli"):
            continue
        lines = path.read_text().splitlines()
        for fn in ast.walk(ast.parse("\n".join(lines))):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for node in ast.walk(fn):
                    if isinstance(node, (ast.Import, ast.ImportFrom)) and "#" not in lines[node.lineno - 1]:
                        unexplained.append(f"{module} line {node.lineno}: {lines[node.lineno - 1].strip()}")
    assert not unexplained, "function-level imports without a reason:\n" + "\n".join(sorted(set(unexplained)))
