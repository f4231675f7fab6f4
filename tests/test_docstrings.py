"""One docstring style for the whole project: NumPy docstrings (rendered by Sphinx's napoleon).

Every public function and method that takes parameters names each in a ``Parameters`` section,
one that returns something has ``Returns`` (``Yields`` for a generator), and a public class
documents its constructor's parameters or its dataclass fields (``Parameters`` or
``Attributes``). Dunders, property setters and ``@overload`` stubs are exempt; a property needs
only its summary. The check parses the sources (``ast``) and the sections as napoleon does.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted(
    [p for p in (ROOT / "mjhop").rglob("*.py") if "analysis" not in p.relative_to(ROOT).parts]
    + list((ROOT / "analysis").rglob("*.py"))
)
SECTION_RULE = re.compile(r"\s*-{3,}\s*")
ENTRY = re.compile(r"^(\s*)(\*{0,2}\w+(?:\s*,\s*\*{0,2}\w+)*)\s*(:.*)?$")
EXEMPT_BASES = ("Protocol", "Error", "Exception", "NamedTuple", "TypedDict", "Enum", "Structure")


def sections(doc: str) -> dict[str, list[str]]:
    """The docstring's NumPy sections: title -> its lines."""
    out: dict[str, list[str]] = {}
    lines = doc.split("\n")
    current = None
    for i, line in enumerate(lines):
        if line.strip() and i + 1 < len(lines) and SECTION_RULE.fullmatch(lines[i + 1]):
            current = line.strip()
            out[current] = []
        elif current is not None and not SECTION_RULE.fullmatch(line):
            out[current].append(line)
    return out


def entries(lines: list[str]) -> set[str]:
    """The names a section documents (its unindented ``name`` or ``name : type`` lines)."""
    indent = min((len(ln) - len(ln.lstrip()) for ln in lines if ln.strip()), default=0)
    names = set()
    for line in lines:
        m = ENTRY.match(line)
        if m and len(m.group(1)) == indent:
            names.update(n.strip().lstrip("*") for n in m.group(2).split(","))
    return names


def _decorators(node: ast.AST) -> list[str]:
    return [ast.unparse(d) for d in getattr(node, "decorator_list", [])]


def function_problems(node: ast.FunctionDef | ast.AsyncFunctionDef, method: bool) -> list[str]:
    decorators = _decorators(node)
    if node.name.startswith("_") or any(
        d.endswith((".setter", ".deleter")) or d.endswith("overload") for d in decorators
    ):
        return []
    doc = ast.get_docstring(node)
    if not doc:
        return [f"{node.name}: no docstring"]
    if any(d.endswith(("property", "cached_property")) for d in decorators):
        return []
    args = node.args
    params = [a.arg for a in [*args.posonlyargs, *args.args, *args.kwonlyargs]]
    if method and params[:1] in (["self"], ["cls"]):
        params = params[1:]
    params += [a.arg for a in (args.vararg, args.kwarg) if a is not None]
    found = sections(doc)
    problems = []
    missing = [p for p in params if p not in entries(found.get("Parameters", []))]
    if missing:
        problems.append(f"{node.name}: Parameters lacks {missing}")
    returns = ast.unparse(node.returns) if node.returns else "None"
    if returns not in ("None", "NoReturn") and not {"Returns", "Yields"} & found.keys():
        problems.append(f"{node.name}: no Returns (or Yields) section")
    return problems


def class_problems(node: ast.ClassDef) -> list[str]:
    if node.name.startswith("_"):
        return []
    doc = ast.get_docstring(node)
    if not doc:
        return [f"class {node.name}: no docstring"]
    problems = []
    init = next(
        (b for b in node.body if isinstance(b, ast.FunctionDef) and b.name == "__init__"), None
    )
    fields: list[str] = []
    if init is not None:
        a = init.args
        fields = [x.arg for x in [*a.posonlyargs, *a.args, *a.kwonlyargs]][1:]
    elif any(d.split("(")[0].endswith("dataclass") for d in _decorators(node)):
        for b in node.body:
            if isinstance(b, ast.AnnAssign) and isinstance(b.target, ast.Name):
                value = ast.unparse(b.value) if b.value is not None else ""
                if "ClassVar" not in ast.unparse(b.annotation) and "init=False" not in value:
                    fields.append(b.target.id)
    exempt = any(ast.unparse(b).endswith(EXEMPT_BASES) for b in node.bases)
    if fields and not exempt:
        found = sections(doc)
        named = entries(found.get("Parameters", [])) | entries(found.get("Attributes", []))
        missing = [f for f in fields if f not in named]
        if missing:
            problems.append(f"class {node.name}: Parameters/Attributes lacks {missing}")
    for b in node.body:
        if isinstance(b, (ast.FunctionDef, ast.AsyncFunctionDef)):
            problems += [f"{node.name}.{p}" for p in function_problems(b, method=True)]
    return problems


def problems_of(source: str) -> list[str]:
    out = []
    for node in ast.parse(source).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            out += [f"{node.lineno}: {p}" for p in function_problems(node, method=False)]
        elif isinstance(node, ast.ClassDef):
            out += [f"{node.lineno}: {p}" for p in class_problems(node)]
    return out


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_public_docstrings_document_parameters_and_returns(path: Path) -> None:
    found = problems_of(path.read_text())
    assert not found, f"{path.relative_to(ROOT)}:\n" + "\n".join(found)


def test_the_check_reads_numpy_sections() -> None:
    good = '''
def f(x: float, *rest: int, scale: float = 1.0) -> float:
    """Scaled.

    Parameters
    ----------
    x, rest
        Inputs.
    scale : float
        Factor.

    Returns
    -------
    float
        x times scale.
    """
'''
    assert problems_of(good) == []
    bad = good.replace("    scale : float\n        Factor.\n", "").replace(
        "Returns\n    -------", ""
    )
    assert problems_of(bad) == [
        "2: f: Parameters lacks ['scale']",
        "2: f: no Returns (or Yields) section",
    ]
    assert problems_of("class C:\n    def __init__(self, a: int) -> None: ...\n") == [
        "1: class C: no docstring"
    ]
