"""Tables and numbers of the docs rendered from the JSON results under ``docs/`` at build time.

A results table is written once, as the JSON the command wrote; the pages name what to show::

    ```{json-table} robustness.json
    :rows: table
    :missing: 0

    mode / actions | {@key}
    truncated | {outcomes.truncated}
    mean length | {length_mean:.1f}
    ```

The argument is one or more ``[alias=]file.json`` (relative to ``docs/``). Each line of the body
is a column, ``Header | template``. A template holds placeholders ``{expr}`` or ``{expr:fmt}``
(``fmt`` a Python format spec). ``expr`` is a dotted path into the row (``a.b.0.c``; a key with
dots, spaces or colons in single quotes: ``outcomes.'fall: collapsed'``), optionally scaled
(``survival.step_down.value*1000``), or ``$alias.path`` (the row of file ``alias`` whose
``:join:`` value equals this row's), or ``@key`` (the row's key when ``:rows:`` is a mapping),
``@file`` (the file's stem), ``@label`` (from ``:labels:``, ``;``-separated), ``@index``.

Options: ``:rows:`` a path to the list or mapping of rows in each file (default: each file is one
row), ``:select: path=v1,v2,...`` keeps the rows whose value is one of those, ``:join: path``,
``:join-rows:`` the rows path of the joined files (default ``:rows:``; ``:join: @index`` joins
by position), ``:missing:`` the text of a missing or null cell (default ``-``), ``:caption:``.

A column whose values are missing in every row is an error (a renamed key fails the build).

The role ``{json}`file.json path fmt``` puts one number into the text the same way
(``fmt`` optional).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

from docutils import nodes
from docutils.parsers.rst import directives
from sphinx.util.docutils import SphinxDirective, SphinxRole

_MISSING = object()
_PLACEHOLDER = re.compile(r"\{([^{}]+)\}")
_SCALE = re.compile(r"^(.*?)([*/])([0-9.eE+-]+)$")


class JsonTableError(ValueError):
    """A spec that does not match its JSON."""


def split_path(path: str) -> list[str]:
    """The segments of a dotted path; a segment in single quotes may hold any character."""
    segments: list[str] = []
    i = 0
    while i < len(path):
        if path[i] == "'":
            end = path.index("'", i + 1)
            segments.append(path[i + 1 : end])
            i = end + 1
            if i < len(path) and path[i] == ".":
                i += 1
        else:
            end = path.find(".", i)
            end = len(path) if end < 0 else end
            segments.append(path[i:end])
            i = end + 1
    return [s for s in segments if s != ""]


def lookup(data: Any, path: str) -> Any:
    """The value at ``path`` in ``data``, or ``_MISSING`` (null counts as missing)."""
    value = data
    for segment in split_path(path):
        if isinstance(value, dict):
            value = value.get(segment, _MISSING)
        elif isinstance(value, list):
            try:
                value = value[int(segment)]
            except (ValueError, IndexError):
                return _MISSING
        else:
            return _MISSING
        if value is _MISSING:
            return _MISSING
    return _MISSING if value is None else value


def split_expr(text: str) -> tuple[str, str]:
    """``expr:fmt`` split at the first colon outside quotes."""
    quoted = False
    for i, char in enumerate(text):
        if char == "'":
            quoted = not quoted
        elif char == ":" and not quoted:
            return text[:i], text[i + 1 :]
    return text, ""


def evaluate(expr: str, row: dict[str, Any]) -> Any:
    """The value of one placeholder expression in a row context (see the module docstring)."""
    expr = expr.strip()
    factor = 1.0
    match = _SCALE.match(expr)
    if match:
        expr = match.group(1)
        number = float(match.group(3))
        factor = number if match.group(2) == "*" else 1.0 / number
    if expr.startswith("@"):
        value = row["@"].get(expr[1:], _MISSING)
    elif expr.startswith("$"):
        alias, _, rest = expr[1:].partition(".")
        joined = row["$"].get(alias, _MISSING)
        value = _MISSING if joined is _MISSING else lookup(joined, rest)
    else:
        value = lookup(row["row"], expr)
    if value is _MISSING or factor == 1.0:
        return value
    return value * factor


def render(template: str, row: dict[str, Any]) -> str | None:
    """The template filled from the row, or None when any placeholder is missing."""
    missing = False

    def fill(match: re.Match[str]) -> str:
        nonlocal missing
        expr, fmt = split_expr(match.group(1))
        value = evaluate(expr, row)
        if value is _MISSING or (isinstance(value, float) and math.isnan(value)):
            missing = True
            return ""
        return format(value, fmt)

    text = _PLACEHOLDER.sub(fill, template)
    return None if missing else text


def load(base: Path, name: str) -> Any:
    path = base / name
    if not path.is_file():
        raise JsonTableError(f"no such JSON file: {name}")
    return json.loads(path.read_text(encoding="utf-8"))


def rows_of(data: Any, path: str | None) -> list[tuple[str | None, Any]]:
    """The (key, row) pairs at ``path`` (a list or a mapping), or the whole file as one row."""
    if not path:
        return [(None, data)]
    found = lookup(data, path)
    if isinstance(found, dict):
        return list(found.items())
    if isinstance(found, list):
        return [(None, item) for item in found]
    raise JsonTableError(f"rows path {path!r} is not a list or a mapping")


def build_rows(
    base: Path,
    files: list[str],
    rows: str | None = None,
    select: str | None = None,
    join: str | None = None,
    join_rows: str | None = None,
    labels: list[str] | None = None,
) -> list[dict[str, Any]]:
    """The row contexts of a table (the part of the directive that needs no Sphinx)."""
    specs = []
    for spec in files:
        alias, sep, name = spec.partition("=")
        if not sep:
            alias, name = Path(spec).stem, spec
        specs.append((alias, name, load(base, name)))
    if join:
        primary = specs[:1]
        tables = {
            alias: {
                json.dumps(i if join == "@index" else lookup(row, join)): row
                for i, (_, row) in enumerate(rows_of(data, join_rows or rows))
            }
            for alias, _, data in specs
        }
    else:
        primary = specs
        tables = {}
    contexts: list[dict[str, Any]] = []
    for _, name, data in primary:
        for key, row in rows_of(data, rows):
            contexts.append({"row": row, "@": {"key": key, "file": Path(name).stem}, "$": {}})
    if select:
        path, _, values = select.partition("=")
        wanted = [float(v) for v in values.split(",")]
        contexts = [
            c
            for c in contexts
            if isinstance(v := lookup(c["row"], path.strip()), (int, float))
            and any(math.isclose(v, w, abs_tol=1e-9) for w in wanted)
        ]
    for index, context in enumerate(contexts):
        context["@"]["index"] = index
        if labels:
            if len(labels) != len(contexts):
                raise JsonTableError(f"{len(labels)} labels for {len(contexts)} rows")
            context["@"]["label"] = labels[index]
        if join:
            key = json.dumps(index if join == "@index" else lookup(context["row"], join))
            context["$"] = {alias: table.get(key, _MISSING) for alias, table in tables.items()}
    return contexts


def parse_columns(lines: list[str]) -> list[tuple[str, str]]:
    columns = []
    for line in lines:
        if not line.strip():
            continue
        header, sep, template = line.partition(" | ")
        if not sep:
            raise JsonTableError(f"a column is 'Header | template', not {line!r}")
        columns.append((header.strip(), template.strip()))
    if not columns:
        raise JsonTableError("a json-table needs at least one column")
    return columns


def table_cells(
    contexts: list[dict[str, Any]], columns: list[tuple[str, str]], missing: str
) -> list[list[str]]:
    """The body cells; a column missing in every row is an error."""
    cells = [[render(template, c) for _, template in columns] for c in contexts]
    for j, (header, template) in enumerate(columns):
        if "{" in template and cells and all(row[j] is None for row in cells):
            raise JsonTableError(f"column {header!r}: {template!r} is missing in every row")
    return [[missing if cell is None else cell for cell in row] for row in cells]


class JsonTable(SphinxDirective):
    required_arguments = 1
    final_argument_whitespace = True
    has_content = True
    option_spec = {
        "rows": directives.unchanged,
        "select": directives.unchanged,
        "join": directives.unchanged,
        "join-rows": directives.unchanged,
        "labels": directives.unchanged,
        "missing": directives.unchanged,
        "caption": directives.unchanged,
    }

    def run(self) -> list[nodes.Node]:
        base = Path(self.env.srcdir)
        files = self.arguments[0].split()
        for spec in files:
            self.env.note_dependency(str(base / (spec.partition("=")[2] or spec)))
        labels = self.options.get("labels")
        try:
            contexts = build_rows(
                base,
                files,
                rows=self.options.get("rows"),
                select=self.options.get("select"),
                join=self.options.get("join"),
                join_rows=self.options.get("join-rows"),
                labels=[s.strip() for s in labels.split(";")] if labels else None,
            )
            columns = parse_columns(list(self.content))
            cells = table_cells(contexts, columns, self.options.get("missing", "-"))
        except (JsonTableError, ValueError, KeyError, TypeError) as error:
            raise self.error(f"json-table {self.arguments[0]}: {error}") from error
        return [self._table([h for h, _ in columns], cells)]

    def _inline(self, text: str) -> list[nodes.Node]:
        parsed, _ = self.state.inline_text(text, self.lineno)
        return parsed or [nodes.Text(text)]

    def _table(self, headers: list[str], cells: list[list[str]]) -> nodes.table:
        table = nodes.table(classes=["json-table"])
        if "caption" in self.options:
            table += nodes.title(text=self.options["caption"])
        tgroup = nodes.tgroup(cols=len(headers))
        table += tgroup
        for _ in headers:
            tgroup += nodes.colspec(colwidth=1)
        thead = nodes.thead()
        tgroup += thead
        thead += self._row(headers)
        tbody = nodes.tbody()
        tgroup += tbody
        for row in cells:
            tbody += self._row(row)
        return table

    def _row(self, texts: list[str]) -> nodes.row:
        row = nodes.row()
        for text in texts:
            paragraph = nodes.paragraph()
            paragraph.extend(self._inline(text))
            row += nodes.entry("", paragraph)
        return row


class JsonValue(SphinxRole):
    """``{json}`file.json path fmt```: one value from a JSON file under docs/."""

    def run(self) -> tuple[list[nodes.Node], list[nodes.system_message]]:
        parts = self.text.split()
        if len(parts) not in (2, 3):
            return self._fail("expected 'file.json path [fmt]'")
        name, expr, fmt = parts[0], parts[1], parts[2] if len(parts) == 3 else ""
        base = Path(self.env.srcdir)
        self.env.note_dependency(str(base / name))
        try:
            data = load(base, name)
        except JsonTableError as error:
            return self._fail(str(error))
        value = evaluate(expr, {"row": data, "@": {}, "$": {}})
        if value is _MISSING:
            return self._fail(f"{expr!r} is missing in {name}")
        return [nodes.Text(format(value, fmt))], []

    def _fail(self, message: str) -> tuple[list[nodes.Node], list[nodes.system_message]]:
        msg = self.inliner.reporter.error(f"json role {self.text!r}: {message}", line=self.lineno)
        return [nodes.problematic(self.rawtext, self.rawtext)], [msg]


def setup(app: Any) -> dict[str, Any]:
    app.add_directive("json-table", JsonTable)
    app.add_role("json", JsonValue())
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
