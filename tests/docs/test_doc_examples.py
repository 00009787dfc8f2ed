"""The getting-started page's runnable examples run and print what the page says they print.

A fenced ``python`` block right after an ``<!-- exec -->`` comment is executed, in page order and in one
namespace (as a notebook would); a fenced ``text`` block right after an ``<!-- output -->`` comment must
equal, line by line, what the block before it printed. The page's blocks are kept fast: no training, no
long rollouts."""

import contextlib
import io
import re
from pathlib import Path

import pytest

PAGE = Path(__file__).resolve().parents[2] / "docs" / "getting-started.md"
BLOCK = re.compile(r"<!--\s*(exec|output)\s*-->\s*\n```(\w+)\s*\n(.*?)\n```", re.DOTALL)


def examples(text: str) -> list[tuple[str, str | None]]:
    """``[(code, expected output or None), ...]`` in page order."""
    out: list[tuple[str, str | None]] = []
    for kind, lang, body in BLOCK.findall(text):
        if kind == "exec":
            assert lang == "python", f"an exec block must be python, not {lang!r}"
            out.append((body, None))
        else:
            assert out and out[-1][1] is None, "an output block must follow an exec block"
            out[-1] = (out[-1][0], body)
    return out


def test_the_page_marks_its_examples():
    found = examples(PAGE.read_text())
    assert len(found) >= 3, "the getting-started page should keep its runnable examples"
    assert all(expected is not None for _, expected in found), "every exec block states what it prints"


@pytest.mark.slow
def test_getting_started_examples_print_what_the_page_says():
    namespace: dict = {"__name__": "__doc_examples__"}
    for i, (code, expected) in enumerate(examples(PAGE.read_text()), 1):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            # the page's own code, run as a reader would run it
            exec(compile(code, f"{PAGE.name}:example{i}", "exec"), namespace)  # noqa: S102
        got = [line.rstrip() for line in buf.getvalue().strip().splitlines()]
        want = [line.rstrip() for line in (expected or "").strip().splitlines()]
        if got != want:
            pytest.fail(f"example {i} printed\n" + "\n".join(got) + "\nthe page says\n" + "\n".join(want))
