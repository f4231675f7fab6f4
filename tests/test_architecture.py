"""The one-way arrows of the README's "Architecture" section, read from the imports.

Every module of ``mjhop`` belongs to one layer; it may import from its own layer and the
layers below, never above, and nothing in ``mjhop`` imports ``analysis``. Imports are parsed
(``ast``), so imports inside functions and under ``TYPE_CHECKING`` count too.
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
        "mjhop.quantities",
        "mjhop.files",
        "mjhop.speeds",
        "mjhop.mjwarn",
        "mjhop.plotstyle",
        "mjhop.messages",
    ),
    "laws": ("mjhop.control", "mjhop.kinematics", "mjhop.ideal"),
    "sim": ("mjhop.sim", "mjhop._core"),
    "consumers": (
        "mjhop.gait",
        "mjhop.runlog",
        "mjhop.env",
        "mjhop.render",
        "mjhop.runplot",
        "mjhop.batch",
        "mjhop.info",
    ),
    "cli": ("mjhop.cli", "mjhop"),  # the package registers the environment
}
RANK = {prefix: rank for rank, prefixes in enumerate(LAYERS.values()) for prefix in prefixes}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer(module: str) -> int:
    """The rank of ``module``'s layer; a module in no layer fails the test, naming it."""
    for prefix in sorted(RANK, key=len, reverse=True):
        if module == prefix or module.startswith(prefix + "."):
            return RANK[prefix]
    raise AssertionError(f"{module} is in no layer of tests/test_architecture.py: add it there")


def imports(path: Path) -> set[str]:
    """The modules ``path`` imports (``from mjhop import x`` counts as ``mjhop.x``)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{alias.name}" for alias in node.names)
    return out


SOURCES = sorted((ROOT / "mjhop").rglob("*.py"))


def test_the_layers_cover_every_module() -> None:
    assert len(SOURCES) > 20  # the package was found
    for path in SOURCES:
        layer(module_name(path))


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: module_name(p))
def test_a_module_imports_only_its_own_layer_and_below(path: Path) -> None:
    me = module_name(path)
    for name in sorted(imports(path)):
        assert name.split(".")[0] != "analysis", f"{me} imports {name}: analysis is above mjhop"
        ancestor = me.startswith(name + ".")  # ``from mjhop import x`` inside mjhop.sim
        if name.split(".")[0] == "mjhop" and _is_module(name) and not ancestor:
            assert layer(name) <= layer(me), (
                f"{me} ({list(LAYERS)[layer(me)]}) imports {name} "
                f"({list(LAYERS)[layer(name)]}), a higher layer"
            )


def _is_module(name: str) -> bool:
    """``name`` is a module or package of the source tree (not a function imported by name)."""
    base = ROOT.joinpath(*name.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def test_the_check_catches_an_upward_import(tmp_path: Path) -> None:
    """The parser sees an import inside a function, and the rank order is the README's."""
    src = tmp_path / "m.py"
    src.write_text("def f():\n    from mjhop.cli import main\n    import analysis.cli\n")
    assert {"mjhop.cli", "mjhop.cli.main", "analysis.cli"} <= imports(src)
    assert layer("mjhop.params") < layer("mjhop.control") < layer("mjhop.sim.simulator")
    assert layer("mjhop.sim") < layer("mjhop.runlog.writer") < layer("mjhop.cli")
