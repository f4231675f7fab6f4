"""Package data: every data file the code reads is declared, shipped, and found by importlib."""

from __future__ import annotations

import ast
from fnmatch import fnmatch
from importlib.resources import files
from pathlib import Path

import pytest

import mjhop
from mjhop.analysis.cli import build_parser
from mjhop.gait import ORBITS_JSON
from mjhop.params import MODEL_XML, asset
from mjhop.sim.backends import build as _core

tomllib = pytest.importorskip("tomllib")  # the standard library from Python 3.11 on

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
SETUPTOOLS = PYPROJECT["tool"]["setuptools"]
#: The packages that carry data, and their directories in the source tree.
DATA_PACKAGES = {
    "mjhop": "mjhop",
    "mjhop.sim.backends": "mjhop/sim/backends",
    "mjhop.assets": "assets",
    "mjhop.runlog": "mjhop/runlog",
}


def data_files(directory: str) -> list[str]:
    """The names of the files of a package directory that are not Python sources."""
    return sorted(p.name for p in (ROOT / directory).iterdir() if p.is_file() and p.suffix != ".py")


def test_every_python_package_of_the_source_tree_is_declared() -> None:
    """A package missing from ``[tool.setuptools] packages`` is left out of the wheel; the
    top-level analysis/ is the package mjhop.analysis (``package-dir``), nothing else."""
    assert SETUPTOOLS["package-dir"]["mjhop.analysis"] == "analysis"
    assert (ROOT / "mjhop" / "analysis").resolve() == ROOT / "analysis"  # the source tree's link
    found = {
        ".".join(p.parent.relative_to(ROOT).parts)
        for p in (ROOT / "mjhop").rglob("__init__.py")
        if p.parent.relative_to(ROOT).parts[:2] != ("mjhop", "analysis")
    } | {
        ".".join(("mjhop", *p.parent.relative_to(ROOT).parts))
        for p in (ROOT / "analysis").rglob("__init__.py")
    }
    assert found <= set(SETUPTOOLS["packages"]), sorted(found - set(SETUPTOOLS["packages"]))


@pytest.mark.parametrize("package", sorted(DATA_PACKAGES))
def test_every_data_file_of_a_package_is_declared_package_data(package: str) -> None:
    directory = DATA_PACKAGES[package]
    assert package in SETUPTOOLS["packages"]
    assert SETUPTOOLS.get("package-dir", {}).get(package, package.replace(".", "/")) == directory
    patterns = SETUPTOOLS["package-data"][package]
    undeclared = [f for f in data_files(directory) if not any(fnmatch(f, p) for p in patterns)]
    assert data_files(directory) and undeclared == []


@pytest.mark.parametrize(
    "package, name", [(pkg, f) for pkg, d in sorted(DATA_PACKAGES.items()) for f in data_files(d)]
)
def test_importlib_resources_finds_each_data_file_with_the_source_bytes(
    package: str, name: str
) -> None:
    source = (ROOT / DATA_PACKAGES[package] / name).read_bytes()
    assert files(package).joinpath(name).read_bytes() == source
    if package == "mjhop.assets":
        assert asset(name).read_bytes() == source


def test_the_model_the_gait_table_and_the_c_source_resolve_through_importlib() -> None:
    assert MODEL_XML == asset("hopper.xml") and MODEL_XML.is_file()
    assert ORBITS_JSON == asset("orbits.json") and ORBITS_JSON.is_file()
    names = ("_core.c", "_rigid.c", "_fleet.c")
    assert _core.SOURCES == tuple(files("mjhop.sim.backends").joinpath(n) for n in names)


def test_a_dev_checkout_writes_the_gait_table_into_the_source_tree() -> None:
    """``mjhop-analyse orbits --write`` writes where the readers look: in an editable install
    (mjhop imported from this tree) that is the source tree's assets/orbits.json."""
    out = Path(build_parser().parse_args(["orbits", "--write"]).out)
    assert out == ORBITS_JSON
    if Path(mjhop.__path__[0]).resolve() == ROOT / "mjhop":
        assert out.resolve() == ROOT / "assets" / "orbits.json"


def test_no_module_finds_data_relative_to_its_own_file() -> None:
    """``__file__``-relative paths point outside the package once it is installed from a wheel."""
    sources = sorted([*ROOT.glob("mjhop/**/*.py"), *ROOT.glob("analysis/**/*.py")])
    uses = [
        f"{path.relative_to(ROOT)}:{node.lineno}"
        for path in sources
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, ast.Name) and node.id == "__file__"
    ]
    assert sources and uses == []


def test_the_declared_license_ships_as_a_file() -> None:
    project = PYPROJECT["project"]
    assert project["license"] == "MIT" and project["license-files"] == ["LICENSE"]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License\n")
