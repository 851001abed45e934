"""The import layers of docs/architecture.md, checked from the AST of every module.

The layer table is written once, in docs/architecture.md (the block after the marker
``<!-- layers -->``); this test reads it from there, so the picture and the check cannot drift.
Every import counts the same: at module level, inside a function (a lazy import is still a
dependency, only a later one) and under ``if TYPE_CHECKING:`` (a type of a higher layer in a
lower module's signature means the lower module knows the higher one).
"""

from __future__ import annotations

import ast
import re
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from tests.conftest import ROOT

PACKAGE = ROOT / "dcpp_sumo"
ARCHITECTURE = ROOT / "docs" / "architecture.md"
ROW = re.compile(r"^\s*(\d+)\s+([\w., ]+?)\s*(?:\(.*\))?\s*$")

NAMEDTUPLE_API = {"_replace", "_asdict", "_fields", "_make", "_field_defaults"}
"""Public methods of named tuples despite their underscore."""
PENDING: set[str] = set()
"""Uses of private names by tests of modules under rework now (the ego, the events, the
report, the CLI): each goes with that work, and its entry with it (a stale entry fails)."""
THIRD_PARTY_PRIVATE = {"parser._actions", "argparse._SubParsersAction"}
"""Private names of other libraries a test reads: argparse has no public way to list the
subcommands of a parser (tests/test_cli.py checks each has a help text)."""


@dataclass(frozen=True)
class Import:
    """One import in ``path`` at ``line``: of the dcpp_sumo (or tests) module ``target``,
    the names ``names`` (empty for ``import x``)."""

    path: Path
    line: int
    target: str
    names: tuple[str, ...]


@cache
def layers() -> dict[str, int]:
    """Module or package (dotted, without ``dcpp_sumo.``; ``dcpp_sumo`` for the package
    itself) → its layer, from the block after ``<!-- layers -->`` in docs/architecture.md."""
    text = ARCHITECTURE.read_text(encoding="utf-8")
    block = text.split("<!-- layers -->", 1)[1].split("```", 2)[1]
    table: dict[str, int] = {}
    for line in block.splitlines()[1:]:  # the fence's info string first
        row = ROW.match(line)
        if row is None:
            assert not line.strip() or line.lstrip().startswith("layer"), line
            continue
        for name in row[2].replace(",", " ").split():
            assert name not in table, f"{name} is in two layers"
            table[name] = int(row[1])
    return table


@cache
def parse(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"))


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer_of(module: str) -> int | None:
    """The layer of a ``dcpp_sumo`` module: that of its longest prefix in the table."""
    if module == "dcpp_sumo":
        return layers().get("dcpp_sumo")
    parts = module.removeprefix("dcpp_sumo.").split(".")
    for n in range(len(parts), 0, -1):
        if (found := layers().get(".".join(parts[:n]))) is not None:
            return found
    return None


@cache
def is_module(dotted: str) -> bool:
    where = ROOT.joinpath(*dotted.split("."))
    return where.with_suffix(".py").is_file() or (where / "__init__.py").is_file()


def imports(path: Path, *, import_time: bool = False) -> Iterator[Import]:
    """Every import of a dcpp_sumo or tests module in ``path``, wherever it stands (with
    ``import_time``, only the statements of the module's body); ``from a import b`` with
    ``a.b`` a module is an import of ``a.b``."""
    here = module_name(path)
    tree = parse(path)
    for node in tree.body if import_time else ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] in ("dcpp_sumo", "tests"):
                    yield Import(path, node.lineno, alias.name, ())
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                package = here.split(".") if path.name == "__init__.py" else here.split(".")[:-1]
                base = ".".join(package[: len(package) - node.level + 1] + ([base] if base else []))
            if base.split(".")[0] not in ("dcpp_sumo", "tests"):
                continue
            plain = tuple(a.name for a in node.names if not is_module(f"{base}.{a.name}"))
            if plain:
                yield Import(path, node.lineno, base, plain)
            for alias in node.names:
                if is_module(f"{base}.{alias.name}"):
                    yield Import(path, node.lineno, f"{base}.{alias.name}", ())


def sources(*folders: str) -> list[Path]:
    return sorted(p for f in folders for p in (ROOT / f).rglob("*.py"))


def where(imp: Import) -> str:
    return f"{imp.path.relative_to(ROOT)}:{imp.line}"


def test_the_layer_table_places_every_module():
    assert layers(), "no layer table in docs/architecture.md"
    unplaced = [module_name(p) for p in sources("dcpp_sumo") if layer_of(module_name(p)) is None]
    assert not unplaced, f"without a layer in docs/architecture.md: {unplaced}"


def test_no_module_imports_a_higher_layer():
    upward = []
    for path in sources("dcpp_sumo"):
        mine = layer_of(module_name(path))
        for imp in imports(path):
            theirs = layer_of(imp.target)
            if mine is not None and theirs is not None and theirs > mine:
                upward.append(f"{where(imp)}: layer {mine} imports {imp.target} (layer {theirs})")
    assert not upward, "\n".join(["", *upward])


def private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def private_imports() -> set[str]:
    return {
        f"{imp.path.relative_to(ROOT)}: from {imp.target} import {name}"
        for path in sources("dcpp_sumo", "tests")
        for imp in imports(path)
        if imp.target != module_name(path)
        for name in imp.names
        if private(name)
    }


def module_aliases(tree: ast.AST, path: Path) -> set[str]:
    """The names ``path`` binds to dcpp_sumo or tests modules and to what it imports from them
    (classes, functions)."""
    names = set()
    for imp in imports(path):
        if not imp.names:
            names.add(imp.target.split(".")[-1])
        names.update(imp.names)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import | ast.ImportFrom):
            names.update(a.asname for a in node.names if a.asname)
    return names


def named_attribute(node: ast.AST) -> tuple[str, str] | None:
    """(object, attribute) of ``setattr``/``getattr``/``hasattr``/``delattr`` with a literal
    name (``monkeypatch.setattr(module, "name", ...)`` too), else None."""
    if not (isinstance(node, ast.Call) and len(node.args) >= 2):
        return None
    func = node.func
    name = func.id if isinstance(func, ast.Name) else getattr(func, "attr", None)
    first, second = node.args[:2]
    if name not in ("setattr", "getattr", "hasattr", "delattr") or not (
        isinstance(second, ast.Constant) and isinstance(second.value, str)
    ):
        return None
    return ast.unparse(first), second.value


def private_attributes() -> set[str]:
    """``module._name`` (or ``setattr(module, "_name", ...)``) of an imported dcpp_sumo module
    or class, in the package; in tests also ``thing._name`` of any object (tests use the
    public interface only, as a user would: a name a test needs is public)."""
    found = set()
    for path in sources("dcpp_sumo", "tests"):
        tree = parse(path)
        aliases = module_aliases(tree, path)
        is_test = path.is_relative_to(ROOT / "tests")
        for node in ast.walk(tree):
            if by_name := named_attribute(node):  # setattr(x, "_y", ...), getattr(x, "_y")
                owner, attr = by_name
                if private(attr) and (owner in aliases or is_test):
                    found.add(f"{path.relative_to(ROOT)}: {owner}.{attr}")
                continue
            if not (isinstance(node, ast.Attribute) and private(node.attr)):
                continue
            owner = node.value.id if isinstance(node.value, ast.Name) else None
            if owner in ("self", "cls") or node.attr in NAMEDTUPLE_API:
                continue
            text = ast.unparse(node)
            if (owner in aliases or is_test) and text not in THIRD_PARTY_PRIVATE:
                found.add(f"{path.relative_to(ROOT)}: {text}")
    return found


def test_no_module_reaches_into_private_names_of_another():
    found = private_imports() | private_attributes()
    assert not (new := sorted(found - PENDING)), "\n".join(["", *new])
    assert not (stale := sorted(PENDING - found)), f"no longer used, remove from PENDING: {stale}"


def test_import_time_imports_have_no_cycle():
    """The imports of the package's module bodies form no cycle (a cycle is an ImportError
    waiting for the next reordering)."""
    graph = {
        module_name(path): {imp.target for imp in imports(path, import_time=True)}
        for path in sources("dcpp_sumo")
    }
    assert not (found := cycles(graph)), found


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle per strongly connected component of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while (w := stack.pop()) != v:
                component.append(w)
            if component:
                out.append(sorted([v, *component]))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_imports_resolve_to_the_module_they_load():
    """``from a import module`` names the module, ``from a.b import name`` names ``a.b``,
    and the longest entry of the table decides a module's layer."""
    found = {imp.target for imp in imports(PACKAGE / "dcpp" / "odd.py")}
    assert {"dcpp_sumo.validate", "dcpp_sumo.network.segments", "dcpp_sumo.errors"} <= found
    assert layer_of("dcpp_sumo.network.segments") < layer_of("dcpp_sumo.dcpp.odd")
    assert layer_of("dcpp_sumo.run.folder") < layer_of("dcpp_sumo.study.participants")
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80


def test_modules_and_functions_stay_small():
    """No module over 600 lines and no function over 80 (docs/architecture.md: one
    responsibility per module; a long function is several steps that want names)."""
    too_long = []
    for path in sorted(PACKAGE.rglob("*.py")):
        text = path.read_text()
        name = path.relative_to(PACKAGE.parent)
        if text.count("\n") > MAX_MODULE_LINES:
            too_long.append(f"{name}: {text.count(chr(10))} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    too_long.append(f"{name}:{node.lineno} {node.name}: {lines} lines")
    assert not too_long, "\n".join(["", *too_long])
