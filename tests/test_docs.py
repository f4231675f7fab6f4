"""The README and the documentation pages: length, links, and the numbers typed in the README
against the JSON results under docs/ that produced them."""

from __future__ import annotations

import importlib.util
import json
import math
import re
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
README = ROOT / "README.md"
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def _module(path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(path.stem, path)
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module
    spec.loader.exec_module(module)
    return module


def _json(name: str) -> Any:
    return json.loads((DOCS / name).read_text(encoding="utf-8"))


def _pages() -> list[Path]:
    return [README, ROOT / "CHANGELOG.md", *sorted(DOCS.rglob("*.md"))]


def test_readme_is_short() -> None:
    assert len(README.read_text(encoding="utf-8").splitlines()) <= 200


@pytest.mark.parametrize("page", _pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page: Path) -> None:
    text = re.sub(r"```.*?```", "", page.read_text(encoding="utf-8"), flags=re.S)
    broken = []
    for target in LINK.findall(text):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue
        path = target.split("#")[0]
        if not (page.parent / path).exists():
            broken.append(target)
    assert not broken, f"{page.name}: {broken}"


def _fmt(value: float, spec: str) -> str:
    return format(value, spec)


def test_readme_numbers_match_their_json() -> None:
    """Every result typed in the README, formatted from the JSON that holds it."""
    readme = README.read_text(encoding="utf-8")
    floquet = _json("floquet.json")["cases"]
    pair = floquet["A"]["matched"][0]
    assert pair["reference"]["label"] == "controlled"
    ref, mj = pair["reference"], pair["mujoco"]
    nsb = [
        b for b in _json("continuation_vd.json")["bifurcations"] if b["name"] == "neimark-sacker"
    ]
    design = _json("design.json")
    expected = [
        f"{ref['re']:.4f} ± {ref['im']:.4f}i",
        f"{mj['re']:.4f} ± {mj['im']:.4f}i",
        *(f"{b['p']:+.6f}".lstrip("+") for b in nsb),
        f"from {design['J_before']:.4f} to\n  {design['J_after']:.4f}",
        f"{_json('robustness_A.json')['survival']['step_down']['value'] * 1000:.1f} mm step down",
        f"{_json('robustness_A_mfpt.json')['mfpt']['mfpt']:.1f} strides",
    ]
    missing = [text for text in expected if text not in readme]
    assert not missing, missing
    assert len(nsb) == 2
    assert all(c["max_nontrivial_diff"] < 0.007 for c in floquet.values())
    assert all(c["models"][m]["internal_stable"] for c in floquet.values() for m in c["models"])
    # "stable from -0.66 to +0.67 m/s": the Neimark-Sacker points, rounded
    assert sorted(round(b["p"], 2) for b in nsb) == [-0.66, 0.67]


def test_schedule_headline_range() -> None:
    """The README's -2.0 .. +1.2 m/s: stable on both models at every checked speed there."""
    points = [p for p in _json("design_schedule.json")["points"] if -2.0 <= p["v_d"] <= 1.2]
    assert min(p["v_d"] for p in points) == -2.0 and max(p["v_d"] for p in points) == 1.2
    assert all(p["reference_worst"] < 1 and p["mujoco_worst"] < 1 for p in points)


def test_event_policy_table_matches_the_module() -> None:
    from mjhop.sim import policy

    text = (DOCS / "simulator.md").read_text(encoding="utf-8")
    rows = re.findall(r"^\| `([A-Z_]+)` \| ([-0-9.e]+)", text, flags=re.M)
    assert len(rows) >= 12
    for name, value in rows:
        assert math.isclose(getattr(policy, name), float(value)), name


def test_json_table_renders_from_a_mapping(tmp_path: Path) -> None:
    jsontable = _module(DOCS / "_ext" / "jsontable.py")
    (tmp_path / "r.json").write_text(
        json.dumps({"table": {"a/b": {"outcomes": {"fall: x": 3}, "n": 0.12345}, "c": {"n": None}}})
    )
    (tmp_path / "s.json").write_text(json.dumps({"table": {"a/b": {"n": 2}, "c": {"n": 5}}}))
    rows = jsontable.build_rows(tmp_path, ["r.json", "s=s.json"], rows="table", join="@index")
    columns = jsontable.parse_columns(
        ["key | {@key}", "x | {outcomes.'fall: x'}", "n | {n*100:.1f} %", "s | {$s.n}"]
    )
    cells = jsontable.table_cells(rows, columns, "-")
    assert cells == [["a/b", "3", "12.3 %", "2"], ["c", "-", "-", "5"]]
    with pytest.raises(jsontable.JsonTableError):
        jsontable.table_cells(rows, jsontable.parse_columns(["typo | {nn}"]), "-")


def _close(a: Any, b: Any) -> bool:
    """Equal structure, floats within 1e-6 relative (a fresh run on another machine)."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_close(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-9)
    return a == b


@pytest.mark.slow
@pytest.mark.parametrize("case", ["A", "B", "C"])
def test_regenerated_floquet_case_matches_the_committed_json(case: str) -> None:
    """docs/floquet.json's case against a fresh run (one test per case: they run in parallel)."""
    regenerate = _module(DOCS / "regenerate.py")
    assert _close(regenerate.floquet_case(case), _json("floquet.json")["cases"][case])


@pytest.mark.slow
def test_regenerated_continuation_matches_the_committed_json() -> None:
    """docs/continuation_vd.json against a fresh run."""
    regenerate = _module(DOCS / "regenerate.py")
    assert _close(regenerate.continuation(), _json("continuation_vd.json"))


def test_random_action_outcomes_add_up() -> None:
    """docs/env.md says the table's outcomes are all of a row's episodes."""
    for row in _json("robustness.json")["table"].values():
        assert sum(row["outcomes"].values()) == row["episodes"]


def test_api_reference_covers_every_module() -> None:
    documented: set[str] = set()
    for page in (DOCS / "api").glob("*.md"):
        text = page.read_text(encoding="utf-8")  # MyST's directive or reST's in eval-rst
        documented |= set(re.findall(r"(?:```\{automodule\}|\.\. automodule::) (\S+)", text))
    modules = set()
    for folder, package in (("mjhop", "mjhop"), ("analysis", "mjhop.analysis")):
        for path in (ROOT / folder).rglob("*.py"):
            parts = [p for p in path.relative_to(ROOT / folder).with_suffix("").parts]
            if folder == "mjhop" and parts[0] == "analysis" or parts[-1] in ("__main__", "_shared"):
                continue
            modules.add(".".join([package, *(p for p in parts if p != "__init__")]))
    assert modules - documented == set()


# Decimal numbers a page may type: inputs (settings, parameters), never a measured result. A
# measured number is rendered from its JSON by the {json} role. Each entry: page -> numbers, reason.
TYPED_INPUTS: dict[str, list[tuple[str, str]]] = {
    "benchmarks.md": [("0.5 1.25 1.15", "a benchmark's target ratio, set in bench/*.py")],
    "continuation.md": [
        ("+0.5", "case A's v_d"),
        ("0.002", "a gain value tried (P_Pi)"),
        ("1.5", "MJCF friction"),
        ("0.1 0.3 0.2", "P_sigma: a continuation's ends and its default"),
    ],
    "design.md": [
        ("1.5", "MJCF friction"),
        ("0.65 0.1 0.7 2.0 -1.0", "the range schedule's inner bound, node spacing and nodes"),
        ("-2.0 -3.0", "the schedule's last committed node and its extension"),
        ("+1.3 +1.5", "the speeds examples/schedule_hold.py holds"),
    ],
    "feedback.md": [("1.5", "MJCF friction"), ("+0.5 -0.5", "the steps' target speeds")],
    "env.md": [
        ("0.65 -0.65", "the supported range"),
        ("0.01", "control_dt"),
        ("0.1 0.05 1.1 -0.05", "reward weights and the bound they make"),
        ("0.2 0.5", "the tracking reward's tolerance"),
        ("0.3 0.45 -0.45 -0.3 -0.03 0.03 -0.1", "task settings (mjhop/env/tasks.py)"),
        ("0.56 0.70 0.75 1.13 1.25 2.05", "the healthy ranges (mjhop/env/termination.py)"),
        ("2.2 1.5", "a section of the paper; MJCF friction"),
    ],
    "model.md": [
        ("2.1", "a section of the paper"),
        ("1.0 0.20 3.3 0.43 7.0 58.7 1.5", "MJCF masses, lengths and friction"),
    ],
    "robustness.md": [
        ("+0.5 0.5 -0.5 -0.01 -0.1 0.05", "v_d, disturbance sizes and bisection resolutions"),
        ("0.4", "the basin's default s"),
        ("0.65 6.5", "the return tolerance: 1 % of the speed scale"),
        ("0.005", "the settling band"),
    ],
    "runlogs.md": [("+0.5 -0.3 0.5", "case speeds and the log's chunk period")],
    "simulator.md": [
        ("2.2", "a section of the paper"),
        ("-0.6 -0.65 -0.60 +0.65 0.01", "ramp targets and a test tolerance"),
        ("0.02 0.1", "the ramp's constants (mjhop.sim.policy)"),
    ],
    "stability.md": [("0.02 0.7 +0.8", "the bisection tolerance and sweep grid speeds")],
}
_DECIMAL = re.compile(r"(?<![\w.])[-+]?\d+\.\d+(?:[eE][-+]?\d+)?")


def _prose(text: str) -> str:
    """A page without fenced blocks, {json} roles, inline code, $$ math, link targets and the
    event-policy table rows (tied to the module by the test above)."""
    text = re.sub(r"^(`{3,})[^\n]*\n.*?^\1[ \t]*$", "", text, flags=re.S | re.M)
    text = re.sub(r"\{json\}`[^`]*`", "", text)
    text = re.sub(r"^\| `[A-Z_]+` \| [-0-9.e]+.*$", "", text, flags=re.M)
    text = re.sub(r"`[^`]*`", "", text)
    text = re.sub(r"\$\$.*?\$\$", "", text, flags=re.S)
    return re.sub(r"\]\([^)]*\)", "]", text)


@pytest.mark.parametrize(
    "page",
    [p for p in sorted(DOCS.glob("*.md")) if p.name != "tutorial.md"],
    ids=lambda p: p.name,
)
def test_no_hand_typed_measured_number(page: Path) -> None:
    """Every decimal in a page's prose is rendered by the {json} role or is an allowed input."""
    allowed = {n for numbers, _ in TYPED_INPUTS.get(page.name, []) for n in numbers.split()}
    found = set(_DECIMAL.findall(_prose(page.read_text(encoding="utf-8"))))
    assert found - allowed == set(), f"typed by hand in {page.name}: {sorted(found - allowed)}"
    assert allowed - found == set(), f"stale allow-list entries: {sorted(allowed - found)}"


def test_mjcf_friction_is_the_allowed_value() -> None:
    """The pages type the MJCF's friction as 1.5: it must be the file's."""
    xml = (ROOT / "assets" / "hopper.xml").read_text(encoding="utf-8")
    assert re.search(r'friction="1\.5[ "]', xml)


def test_derived_json_is_recomputed_from_the_committed_json() -> None:
    regenerate = _module(DOCS / "regenerate.py")
    assert regenerate.derived() == _json("derived.json")


def test_one_off_results_name_their_command() -> None:
    """The zero-action task table comes from the command it names (about 10 min, not rerun)."""
    tasks = _json("tasks_zero_action.json")
    assert tasks["command"] == "python docs/regenerate.py tasks"
    env = (DOCS / "env.md").read_text(encoding="utf-8")
    for task, row in tasks["tasks"].items():
        assert sum(row["endings"].values()) == row["episodes"]
        assert f"tasks_zero_action.json tasks.{task}.speed_error" in env


def test_the_feedback_why_file_matches_the_feedback_table() -> None:
    """docs/robustness_feedback_why.json is of the committed feedback table: its failed basin
    samples are the table's, and every table file ran the shipped feedback file."""
    why = _json("robustness_feedback_why.json")
    assert why["command"] == "python docs/regenerate.py robustness-feedback"
    for case in ("A", "B", "C"):
        table = _json(f"robustness_{case}_feedback.json")
        assert table["feedback"] == _json(f"robustness_{case}_feedback_mfpt.json")["feedback"]
        assert table["feedback"] == "assets/feedback.json"
        failed = [i for i, why in enumerate(table["basin"]["outcomes"]) if why is not None]
        assert [f["sample"] for f in why[case]["basin_failures"]] == failed


def _collected(files: list[str]) -> list[str]:
    """The node ids pytest collects from ``files`` (its collection, in a subprocess)."""
    import subprocess

    out = subprocess.run(
        [sys.executable, "-m", "pytest", "--collect-only", "-q", "-n", "0", "-p", "no:random_order",
         "-p", "no:cacheprovider", *files],
        capture_output=True, text=True, cwd=ROOT, timeout=300,
    )  # fmt: skip
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    return [line.strip() for line in out.stdout.splitlines() if "::" in line]


def test_the_hostile_input_table_counts_what_the_suite_tries() -> None:
    """docs/hostile_input.json: each row's ``tried`` is the number of test cases of its tests as
    pytest collects them (times ``examples_per_test``, tests/test_fuzz.py's max_examples, for
    the Hypothesis row), and ``total`` their sum; docs/hostile_input.md renders it."""
    doc = _json("hostile_input.json")
    specs = [spec for row in doc["rows"] for spec in row["tests"]]
    ids = _collected(sorted({spec.split("::")[0] for spec in specs}))

    def count(spec: str) -> int:
        return sum(i == spec or i.startswith((spec + "[", spec + "::")) for i in ids)

    fuzz = (ROOT / "tests" / "test_fuzz.py").read_text(encoding="utf-8")
    per_test = int(re.search(r"max_examples=(\d+)", fuzz).group(1))  # type: ignore[union-attr]
    assert doc["examples_per_test"] == per_test
    for row in doc["rows"]:
        counts = {spec: count(spec) for spec in row["tests"]}
        assert all(counts.values()), f"no such test: {counts}"
        fuzzed = all(spec.startswith("tests/test_fuzz.py::") for spec in row["tests"])
        tried = sum(counts.values()) * (per_test if fuzzed else 1)
        assert row["tried"] == tried, f"{row['input']}: the suite tries {tried}"
    assert doc["total"] == sum(row["tried"] for row in doc["rows"])
    page = (DOCS / "hostile_input.md").read_text(encoding="utf-8")
    assert "```{json-table} hostile_input.json" in page
    assert re.search(r"^hostile_input$", (DOCS / "index.md").read_text(), re.MULTILINE)
