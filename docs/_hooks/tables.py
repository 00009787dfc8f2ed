"""MkDocs hook: tables and figures quoted from the JSON records in ``benchmarks/results/``.

A page never retypes a measured number. It names the record and the fields instead, and this hook
replaces the marker with the value (or a markdown table) when the site is built:

    {{ table("benchmarks/results/x.json", data="tables.per_rod") }}
        a node ``{"columns": [...], "rows": [[...], ...]}`` rendered as it is

    {{ table("benchmarks/results/x.json", each="per_robot", keys=["alpha0", "beta1"],
             columns=["robot", "LSTM"], cells=["{key}", "{row[lstm][mean]:.2f}"]) }}
        one row per item of a dict (or list) at ``each``; ``keys`` picks and orders them; each cell is a
        Python format string over ``key``, ``row`` (the item) and ``root`` (the whole record)

    {{ table("benchmarks/results/x.json", columns=["controller", "error"],
             rows=[["LSTM alone", "{root[lstm][mean]:.2f}"], ["adaptive", "{root[adaptive][mean]:.2f}"]]) }}
        rows written out, each cell formatted over ``root``

    {{ value("benchmarks/results/x.json", "{root[adaptive][mean]:.2f}") }}
        one formatted value inside a sentence

    also={"other": "benchmarks/results/y.json"} (for table and value)
        more records, named in the format strings as ``{other[...]}``

    {{ source("benchmarks/results/x.json") }}
        a line naming the record and its provenance (command, commit, machine)

Paths are relative to the repository root (the folder of ``mkdocs.yml``). Dict keys that look like
integers (``{row[robot_steps_per_s][1024]}``) are looked up as strings too; ``None`` formats as ``-``;
the format spec ``pm2`` turns a ``{"mean", "std"}`` dict into ``mean +- std`` with 2 decimals, and ``ms1``
seconds into milliseconds with 1 decimal.
Markers inside fenced code blocks are left alone, so the syntax can be shown. A missing file, a missing
key or a malformed marker stops the build with the page and the marker named.
"""

from __future__ import annotations

import ast
import json
import re
import string
from pathlib import Path
from typing import Any

from mkdocs.exceptions import PluginError

MARKER = re.compile(r"\{\{\s*(table|value|source)\((.*?)\)\s*\}\}", re.DOTALL)
FENCE = re.compile(r"^\s*(```|~~~)")

_cache: dict[Path, Any] = {}


class _Formatter(string.Formatter):
    """``str.format`` with string lookups for integer-looking keys and ``None`` shown as ``-``."""

    def get_field(self, field_name, args, kwargs):
        first, rest = _formatter_field_name_split(field_name)
        obj = self.get_value(first, args, kwargs)
        for is_attr, key in rest:
            if is_attr:
                obj = obj[key] if isinstance(obj, dict) else getattr(obj, key)
            elif isinstance(obj, dict):
                if key in obj:
                    obj = obj[key]
                elif str(key) in obj:
                    obj = obj[str(key)]
                else:
                    raise KeyError(f"{key!r} (keys: {', '.join(map(str, list(obj)[:12]))})")
            else:
                obj = obj[int(key)]
        return obj, first

    def format_field(self, value, format_spec):
        if value is None:
            return "-"
        if format_spec.startswith("pm") and isinstance(value, dict):
            digits = int(format_spec[2:] or 2)
            return f"{value['mean']:.{digits}f} +- {value['std']:.{digits}f}"
        if format_spec.startswith("ms") and isinstance(value, (int, float)):
            return f"{value * 1000:.{int(format_spec[2:] or 1)}f}"
        return super().format_field(value, format_spec)


def _formatter_field_name_split(name):
    import _string  # the parser str.format itself uses

    return _string.formatter_field_name_split(name)


_FMT = _Formatter()


def _load(root: Path, rel: str) -> Any:
    path = (root / rel).resolve()
    if path not in _cache:
        if not path.is_file():
            raise FileNotFoundError(f"no such record: {rel}")
        _cache[path] = json.loads(path.read_text())
    return _cache[path]


def _at(node: Any, path: str | list | None) -> Any:
    if path is None:
        return node
    parts = path if isinstance(path, list) else path.split(".")
    for part in parts:
        if isinstance(node, list):
            node = node[int(part)]
        elif part in node:
            node = node[part]
        else:
            raise KeyError(f"{part!r} not found at {path!r}")
    return node


def _cell(value: Any) -> str:
    text = "-" if value is None else str(value)
    return text.replace("|", "\\|").replace("\n", " ")


def _render(columns: list, rows: list[list]) -> str:
    lines = ["| " + " | ".join(_cell(c) for c in columns) + " |", "|" + " --- |" * len(columns)]
    for row in rows:
        if len(row) != len(columns):
            raise ValueError(f"a row has {len(row)} cells for {len(columns)} columns: {row!r}")
        lines.append("| " + " | ".join(_cell(c) for c in row) + " |")
    return "\n".join(lines)


def _others(root_dir: Path, also: dict | None) -> dict:
    return {name: _load(root_dir, rel) for name, rel in (also or {}).items()}


def table(root_dir: Path, path: str, data=None, each=None, keys=None, cells=None, rows=None, columns=None,
          also=None):
    record = _load(root_dir, path)
    more = _others(root_dir, also)
    if data is not None:
        node = _at(record, data)
        return _render(columns or node["columns"], node["rows"])
    if columns is None:
        raise ValueError("columns are required unless data= names a stored table")
    if each is not None:
        node = _at(record, each)
        items = list(node.items()) if isinstance(node, dict) else list(enumerate(node))
        if keys is not None:
            lookup = {str(k): v for k, v in items}
            items = [(k, lookup[str(k)]) for k in keys]
        if cells is None:
            raise ValueError("each= needs cells=")
        out = [[_FMT.format(c, key=k, row=v, root=record, **more) for c in cells] for k, v in items]
        return _render(columns, out)
    if rows is None:
        raise ValueError("give data=, each= with cells=, or rows=")
    return _render(columns, [[_FMT.format(c, root=record, **more) for c in row] for row in rows])


def value(root_dir: Path, path: str, fmt: str, also=None) -> str:
    return _FMT.format(fmt, root=_load(root_dir, path), **_others(root_dir, also))


def source(root_dir: Path, path: str) -> str:
    prov = _load(root_dir, path).get("provenance")
    if not prov:
        raise KeyError(f"{path} has no provenance record")
    bits = [f"`{prov['command']}`"]
    if prov.get("commit"):
        bits.append(f"commit `{prov['commit'][:10]}`")
    if prov.get("machine"):
        bits.append(prov["machine"])
    return f"<small>Source: `{path}` ({'; '.join(bits)}).</small>"


_FUNCS = {"table": table, "value": value, "source": source}


def _call(kind: str, args_src: str, root_dir: Path):
    tree = ast.parse(f"f({args_src})", mode="eval").body
    args = [ast.literal_eval(a) for a in tree.args]
    kwargs = {k.arg: ast.literal_eval(k.value) for k in tree.keywords}
    return str(_FUNCS[kind](root_dir, *args, **kwargs))


def expand(markdown: str, root_dir: Path, where: str = "<page>") -> str:
    """Replace every marker outside fenced code blocks (the hook's work, callable from tests)."""
    out, block, in_fence, fence = [], [], False, ""

    def flush():
        text = "".join(block)

        def repl(m):
            try:
                return _call(m.group(1), m.group(2), root_dir)
            except Exception as exc:  # noqa: BLE001 - every failure names the page and the marker
                raise PluginError(f"{where}: cannot expand {m.group(0)[:120]!r}: {type(exc).__name__}: {exc}")

        out.append(MARKER.sub(repl, text))
        block.clear()

    for line in markdown.splitlines(keepends=True):
        m = FENCE.match(line)
        if in_fence:
            out.append(line)
            if m and m.group(1) == fence:
                in_fence = False
        elif m:
            flush()
            out.append(line)
            in_fence, fence = True, m.group(1)
        else:
            block.append(line)
    flush()
    return "".join(out)


def on_page_markdown(markdown, page, config, files):
    root_dir = Path(config["config_file_path"]).resolve().parent
    return expand(markdown, root_dir, where=page.file.src_path)
