"""The documentation site builds (``mkdocs build --strict``), its API pages name every public name, and the
hook that quotes ``benchmarks/results/`` renders tables and values as documented."""

import ast
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
API = ROOT / "docs" / "api"


def _public_names(init: Path) -> set[str]:
    """The names a package's ``__init__`` re-exports (``from .x import Name as Name``), read statically."""
    names = set()
    for node in ast.parse(init.read_text()).body:
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            names.update(a.asname for a in node.names if a.asname and a.asname == a.name)
    return names


def _documented(package: str) -> list[str]:
    pages = "\n".join(p.read_text() for p in API.glob("*.md"))
    return re.findall(rf"^::: {package}\.(\w+)\s*$", pages, re.MULTILINE)


@pytest.mark.parametrize("package", ["jaxsoft", "hw_bridge"])
def test_api_pages_name_every_public_name_once(package):
    public = _public_names(ROOT / package / "__init__.py")
    documented = _documented(package)
    assert public, f"no public names read from {package}/__init__.py"
    missing = sorted(public - set(documented))
    extra = sorted(set(documented) - public)
    twice = sorted({n for n in documented if documented.count(n) > 1})
    assert not missing, f"public names without an entry in docs/api/: {missing}"
    assert not extra, f"docs/api/ entries that are not public names of {package}: {extra}"
    assert not twice, f"documented more than once: {twice}"


def _hook():
    spec = importlib.util.spec_from_file_location("_doc_tables_hook", ROOT / "docs" / "_hooks" / "tables.py")
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except ImportError as exc:  # the hook imports mkdocs for its error type
        pytest.skip(f"mkdocs is not installed ({exc}); pip install -e '.[docs]'")
    return module


def test_hook_renders_tables_values_and_leaves_code_alone(tmp_path):
    hook = _hook()
    (tmp_path / "r.json").write_text(
        '{"provenance": {"command": "run it", "commit": "0123456789abcdef", "machine": "a CPU"},'
        ' "per": {"a": {"x": {"mean": 1.234, "std": 0.5}, "n": 1024},'
        '         "b": {"x": {"mean": 2.0, "std": 0.25}, "n": 7}},'
        ' "by_batch": {"64": 0.0123}, "tables": {"t": {"columns": ["k", "v"], "rows": [["a", "1 | 2"]]}}}')
    page = (
        '{{ table("r.json", each="per", columns=["robot", "x", "n"],\n'
        '         cells=["{key}", "{row[x]:pm1}", "{row[n]:,}"]) }}\n'
        'v = {{ value("r.json", "{root[by_batch][64]:ms1} ms") }}\n'
        '{{ table("r.json", data="tables.t") }}\n'
        '```text\n{{ value("missing.json", "{root}") }}\n```\n'
        '{{ source("r.json") }}\n')
    out = hook.expand(page, tmp_path)
    assert "| robot | x | n |\n| --- | --- | --- |\n| a | 1.2 +- 0.5 | 1,024 |\n| b | 2.0 +- 0.2 | 7 |" in out
    assert "v = 12.3 ms" in out
    assert "| a | 1 \\| 2 |" in out
    assert '{{ value("missing.json", "{root}") }}' in out          # inside a fence: shown, not expanded
    assert "Source: `r.json` (`run it`; commit `0123456789`; a CPU)" in out


def test_hook_stops_on_a_missing_key(tmp_path):
    hook = _hook()
    (tmp_path / "r.json").write_text('{"a": {"b": 1}}')
    with pytest.raises(Exception, match="page.md.*cannot expand"):
        hook.expand('{{ value("r.json", "{root[a][c]}") }}', tmp_path, where="page.md")


@pytest.mark.slow
def test_mkdocs_build_strict(tmp_path):
    for module in ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python"):
        if importlib.util.find_spec(module.split(".")[0]) is None:
            pytest.skip(f"{module} is not installed: pip install -e '.[docs]'")
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
        check=False, cwd=ROOT, capture_output=True, text=True, timeout=600,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    site = tmp_path / "site"
    assert "jaxsoft.FourChamberRobot" in (site / "api" / "plants" / "index.html").read_text()
    adaptive = (site / "measurements" / "adaptive" / "index.html").read_text()
    assert "{{ table(" not in adaptive and "{{ value(" not in adaptive  # every marker was expanded
