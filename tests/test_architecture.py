"""The one-way arrows of the docs' "Architecture" page, read from the imports.

Every module of ``mjhop`` (``mjhop.analysis`` included: the top-level ``analysis/`` folder,
installed as ``mjhop.analysis``) belongs to one layer; it may import from its own layer and the
layers below, never above. Imports are parsed (``ast``), so imports inside functions count; in
the layer test ``TYPE_CHECKING`` blocks count too, in the cycle test they do not (they never
run). No module outside the two command-line packages imports argparse.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The layers, lowest first, by module prefix (the longest matching prefix decides).
LAYERS: dict[str, tuple[str, ...]] = {
    "foundations": (
        "mjhop.params",
        "mjhop.schedule",
        "mjhop.feedback",
        "mjhop.transition",
        "mjhop.quantities",
        "mjhop.files",
        "mjhop.speeds",
        "mjhop.mjwarn",
        "mjhop.signals",
        "mjhop.messages",
        "mjhop.pool",
        "mjhop.pacing",
    ),
    "laws": ("mjhop.control", "mjhop.kinematics", "mjhop.ideal"),
    "sim": ("mjhop.sim",),
    "consumers": (
        "mjhop.gait",
        "mjhop.runlog",
        "mjhop.env",
        "mjhop.pictures",
        "mjhop.batch",
        "mjhop.info",
    ),
    "cli": ("mjhop.cli",),
    "maps": ("mjhop.analysis.maps",),
    "floquet": ("mjhop.analysis.floquet",),
    "continuation": ("mjhop.analysis.continuation",),
    "robustness": ("mjhop.analysis.robustness",),
    "design": ("mjhop.analysis.design",),
    "figures": ("mjhop.analysis.figures",),
    "analysis cli": ("mjhop.analysis.cli",),
    # the packages themselves: mjhop registers the environment; mjhop.analysis is an index
    "packages": ("mjhop", "mjhop.analysis"),
}
RANK = {prefix: rank for rank, prefixes in enumerate(LAYERS.values()) for prefix in prefixes}
#: The command-line packages: the only ones that parse arguments.
CLI = ("mjhop.cli", "mjhop.analysis.cli")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[0] == "analysis":
        parts = ["mjhop", *parts]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer(module: str) -> int:
    """The rank of ``module``'s layer; a module in no layer fails the test, naming it."""
    for prefix in sorted(RANK, key=len, reverse=True):
        if module == prefix or module.startswith(prefix + "."):
            return RANK[prefix]
    raise AssertionError(f"{module} is in no layer of tests/test_architecture.py: add it there")


def _type_checking(node: ast.AST) -> bool:
    test = getattr(node, "test", None)
    return isinstance(node, ast.If) and (
        (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
        or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")
    )


def imports(path: Path, runtime_only: bool = False) -> set[str]:
    """The modules ``path`` imports (``from mjhop import x`` counts as ``mjhop.x``);
    ``runtime_only``: without the imports under ``if TYPE_CHECKING:``."""
    tree = ast.parse(path.read_text(), str(path))
    skipped = set()
    if runtime_only:
        for node in ast.walk(tree):
            if _type_checking(node):
                skipped.update(id(n) for n in ast.walk(node))
    out: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{alias.name}" for alias in node.names)
    return out


SOURCES = sorted(
    [p for p in (ROOT / "mjhop").rglob("*.py") if "analysis" not in p.relative_to(ROOT).parts]
    + list((ROOT / "analysis").rglob("*.py"))
)
MODULES = {module_name(p): p for p in SOURCES}


def test_the_layers_cover_every_module() -> None:
    assert len(SOURCES) > 60  # both packages were found
    for path in SOURCES:
        layer(module_name(path))


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: module_name(p))
def test_a_module_imports_only_its_own_layer_and_below(path: Path) -> None:
    me = module_name(path)
    for name in sorted(imports(path)):
        ancestor = me.startswith(name + ".")  # ``from mjhop import x`` inside mjhop.sim
        if name in MODULES and not ancestor:
            assert layer(name) <= layer(me), (
                f"{me} ({list(LAYERS)[layer(me)]}) imports {name} "
                f"({list(LAYERS)[layer(name)]}), a higher layer"
            )


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: module_name(p))
def test_only_the_command_lines_parse_arguments(path: Path) -> None:
    me = module_name(path)
    if any(me == c or me.startswith(c + ".") for c in CLI):
        return
    names = imports(path)
    assert "argparse" not in names, f"{me} imports argparse: that is the CLI packages' work"
    if me.startswith("mjhop.analysis"):
        return  # the analysis CLI builds on mjhop.cli; the analysis library does not
    assert not any(n == "mjhop.cli" or n.startswith("mjhop.cli.") for n in names), me


def runtime_graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports when it runs (a ``from pkg import name``
    counts as pkg.name when that is a module, else as pkg)."""
    graph = {}
    for me, path in MODULES.items():
        deps = set()
        for name in imports(path, runtime_only=True):
            while name and name not in MODULES:
                name = name.rpartition(".")[0]
            if name and name != me and not me.startswith(name + "."):
                deps.add(name)
        graph[me] = deps
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while (w := stack.pop()) != v:
                comp.append(w)
            if comp:
                out.append(sorted([v, *comp]))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_there_is_no_runtime_import_cycle() -> None:
    found = cycles(runtime_graph())
    assert not found, "import cycles: " + "; ".join(" <-> ".join(c) for c in found)


def test_the_checks_catch_an_upward_import_and_a_cycle(tmp_path: Path) -> None:
    """The parser sees an import inside a function and skips TYPE_CHECKING for cycles; the
    rank order is the docs'; a two-module cycle is found."""
    src = tmp_path / "m.py"
    src.write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import mjhop.gait\n"
        "def f():\n    from mjhop.cli import main\n    import mjhop.analysis.cli\n"
    )
    assert {"mjhop.cli", "mjhop.cli.main", "mjhop.analysis.cli", "mjhop.gait"} <= imports(src)
    assert "mjhop.gait" not in imports(src, runtime_only=True)
    assert layer("mjhop.params") < layer("mjhop.control") < layer("mjhop.sim.simulator")
    assert layer("mjhop.sim") < layer("mjhop.runlog.writer") < layer("mjhop.cli")
    assert layer("mjhop.analysis.maps.mujoco") < layer("mjhop.analysis.floquet.orbit")
    assert layer("mjhop.analysis.design.gains") < layer("mjhop.analysis.figures.paper")
    assert cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]
    assert cycles({"a": {"b"}, "b": set()}) == []
