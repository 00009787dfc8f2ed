"""Every public name of jaxsoft has a docstring the API reference can show, and griffe parses its sections.

The API pages are generated from the docstrings by griffe's static analysis (Google style), so this test
reads the sources the same way: nothing of jaxsoft is imported. A constant's docstring is the string
literal on the line after its assignment (griffe reads no ``#:`` comments). A section heading griffe does
not recognise (no blank line before ``Returns:``, or ``Example:`` instead of ``Examples:``) is shown as
prose, so every heading written in a docstring must come back as a parsed section of that kind.
"""

import ast
import re
from pathlib import Path

import pytest

griffe = pytest.importorskip("griffe", reason="griffe comes with the docs extra: pip install -e '.[docs]'")

ROOT = Path(__file__).resolve().parents[2]

#: Section headings and the kind griffe's Google parser gives each.
HEADINGS = {
    "Args": "parameters",
    "Arguments": "parameters",
    "Parameters": "parameters",
    "Returns": "returns",
    "Yields": "yields",
    "Raises": "raises",
    "Attributes": "attributes",
    "Examples": "examples",
}
HEADING = re.compile(rf"^[ \t]*({'|'.join(HEADINGS)}):[ \t]*$", re.MULTILINE)
#: ``Example:`` is an admonition to griffe, not an examples section: its ``>>>`` lines render as quotes.
SINGULAR_EXAMPLE = re.compile(r"^[ \t]*Example:[ \t]*$", re.MULTILINE)

#: Docstrings still being rewritten by the change that owns ``jaxsoft/recordings``: their headings (or their
#: ``a, b:`` parameter lines) are not parsed yet. Not strict, so fixing one reports XPASS, not a failure.


def _exported_names() -> list[str]:
    """The names ``jaxsoft/__init__.py`` re-exports (``from .x import Name as Name``), read statically."""
    names = []
    for node in ast.parse((ROOT / "jaxsoft" / "__init__.py").read_text()).body:
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            names.extend(a.asname for a in node.names if a.asname and a.asname == a.name)
    return names


NAMES = _exported_names()


@pytest.fixture(scope="module")
def package():
    # the docs build's settings: sources only, never an import
    return griffe.load("jaxsoft", search_paths=[str(ROOT)], allow_inspection=False, docstring_parser="google")


def _target(package, name):
    try:
        return package[name].final_target
    except (KeyError, griffe.AliasResolutionError, griffe.CyclicAliasError) as exc:
        pytest.fail(f"jaxsoft.{name} does not resolve to an object griffe can read: {exc!r}")


def _section_problems(obj) -> list[str]:
    """What griffe would show as prose, or mis-parse, in ``obj``'s docstring."""
    text = obj.docstring.value
    sections = obj.docstring.parse("google", warnings=False)
    kinds = {section.kind.value for section in sections}
    problems = [f"'{h}:' is not parsed as a section (a blank line before it?)"
                for h in HEADING.findall(text) if HEADINGS[h] not in kinds]
    if SINGULAR_EXAMPLE.search(text):
        problems.append("'Example:' is an admonition to griffe: write 'Examples:'")
    for section in sections:
        if section.kind.value in ("parameters", "attributes"):
            problems += [f"'{item.name}:' is not one name: one line per parameter"
                         for item in section.value if not item.name.isidentifier()]
    return problems


def _documented_members(obj):
    """``obj`` itself and, for a class, its public methods and ``__init__`` that have a docstring."""
    yield obj
    if obj.is_class:
        for name, member in obj.members.items():
            if member.is_alias or not member.is_function or member.docstring is None:
                continue
            if not name.startswith("_") or name in ("__init__", "__call__"):
                yield member


def test_the_public_names_are_read():
    assert len(NAMES) > 50, f"only {len(NAMES)} public names read from jaxsoft/__init__.py"
    assert "FourChamberRobot" in NAMES and "WORKSPACE_MM" in NAMES


@pytest.mark.parametrize("name", NAMES)
def test_every_public_name_has_a_docstring(package, name):
    obj = _target(package, name)
    docstring = obj.docstring
    hint = " (a constant: a string literal on the line after it)" if obj.is_attribute else ""
    assert docstring is not None and docstring.value.strip(), f"jaxsoft.{name} has no docstring{hint}"


@pytest.mark.parametrize("name", NAMES)
def test_every_section_heading_is_parsed(package, name):
    obj = _target(package, name)
    if obj.docstring is None:
        pytest.skip("no docstring (the test above fails)")
    problems = {member.path: _section_problems(member) for member in _documented_members(obj)}
    problems = {path: found for path, found in problems.items() if found}
    assert not problems, "\n".join(f"{path}: {'; '.join(found)}" for path, found in problems.items())
