"""Property tests of the CSV parser's guards: a number reads back as itself, a bad cell is named by its row,
line and column wherever it is, and time going backwards is named by its row."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from _rec_helpers import write_csv
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from jaxsoft._errors import DatasetError
from jaxsoft.recordings import ImportSpec, import_recording
from jaxsoft.recordings._read import MISSING, parse_number, read_csv

COLUMNS = ("time", "px", "py", "a0", "a1")
SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _not_a_number(text: str) -> bool:
    if text.strip() in MISSING:
        return False
    try:
        float(text)
    except ValueError:
        return True
    return False


@given(st.floats(allow_nan=False))
@SETTINGS
def test_a_number_reads_back_as_itself(x):
    assert parse_number(repr(x)) == x
    assert parse_number(f"  {x!r}  ") == x


@given(st.sampled_from(sorted(MISSING)))
def test_missing_texts_read_as_nan(text):
    assert math.isnan(parse_number(text))


@given(st.text().filter(_not_a_number))
@SETTINGS
def test_anything_else_is_refused(text):
    with pytest.raises(ValueError):
        parse_number(text)


def _table(n: int, rng) -> dict:
    return {"time": np.arange(n) * 0.01, "px": rng.normal(size=n), "py": rng.normal(size=n),
            "a0": rng.uniform(0, 5, n), "a1": rng.uniform(0, 5, n)}


@given(n=st.integers(3, 40), data=st.data(),
       junk=st.text(alphabet=st.characters(blacklist_characters="\r\n", blacklist_categories=("Cs",)),
                    min_size=1, max_size=12).filter(_not_a_number))
@SETTINGS
def test_a_bad_cell_is_named_by_row_line_and_column(n, data, junk):
    row = data.draw(st.integers(0, n - 1))
    col = data.draw(st.sampled_from(COLUMNS))
    with tempfile.TemporaryDirectory() as tmp:
        path = write_csv(Path(tmp) / "r.csv", _table(n, np.random.default_rng(n)), overrides={(row, col): junk})
        with pytest.raises(DatasetError) as err:
            read_csv(path, positions=("px", "py"), actions=("a0", "a1"), time="time")
    assert f"r.csv, row {row + 1} (line {row + 2}), column '{col}': " in str(err.value)
    assert "is not a number" in str(err.value)


@given(n=st.integers(3, 40), data=st.data(), missing=st.sampled_from(["", "nan", "NA"]))
@SETTINGS
def test_a_missing_time_or_action_is_an_error_a_missing_position_is_kept(n, data, missing):
    row = data.draw(st.integers(0, n - 1))
    col = data.draw(st.sampled_from(COLUMNS))
    with tempfile.TemporaryDirectory() as tmp:
        path = write_csv(Path(tmp) / "m.csv", _table(n, np.random.default_rng(n)), overrides={(row, col): missing})
        if col in ("px", "py"):
            rec = read_csv(path, positions=("px", "py"), actions=("a0", "a1"), time="time")
            assert np.isnan(rec.positions[row, ("px", "py").index(col)])
            assert np.isfinite(np.delete(rec.positions, row, axis=0)).all()
        else:
            with pytest.raises(DatasetError, match=rf"m\.csv, row {row + 1} \(line {row + 2}\), column '{col}': "
                                                   "value .* is missing"):
                read_csv(path, positions=("px", "py"), actions=("a0", "a1"), time="time")


@given(n=st.integers(30, 200), data=st.data(), back=st.floats(1e-4, 10.0))
@SETTINGS
def test_time_going_backwards_is_named_by_its_first_row(n, data, back):
    k = data.draw(st.integers(1, n - 1))
    table = _table(n, np.random.default_rng(n))
    table["time"] = table["time"].copy()
    table["time"][k:] -= table["time"][k] - table["time"][k - 1] + back  # row k comes before row k - 1
    with tempfile.TemporaryDirectory() as tmp:
        path = write_csv(Path(tmp) / "t.csv", table)
        spec = ImportSpec(positions=("px", "py"), actions=("a0", "a1"), alignment="after", position_unit="mm",
                          period_s=0.05)
        with pytest.raises(DatasetError, match=rf"t\.csv, row {k + 1} \(line {k + 2}\), column 'time': "
                                               "time goes backwards"):
            import_recording(path, spec)
