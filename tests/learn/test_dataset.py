import json
import zipfile

import numpy as np
import pytest

from jaxsoft.learn._dataset import DatasetWriter, load_dataset, save_dataset
from jaxsoft._errors import DatasetError


def _arrays(T=20, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1, 1, (T, 2)), rng.normal(0, 10, (T + 1, 2))


def test_round_trip_keeps_arrays_and_metadata(tmp_path):
    a, p = _arrays()
    path = tmp_path / "d.npz"
    save_dataset(path, a, p, robot="alpha0", period_s=0.3, seed=7, extra={"max_delta": 0.1})
    ds = load_dataset(path, expected_robot="alpha0", expected_period_s=0.3, expected_dims=(2, 2))
    np.testing.assert_array_equal(ds.actions, a)
    np.testing.assert_array_equal(ds.positions, p)
    m = ds.metadata
    assert (m["robot"], m["seed"], m["period_s"], m["n_samples"]) == ("alpha0", 7, 0.3, 20)
    assert m["units"] == {"positions": "mm", "actions": "1"}
    assert m["max_delta"] == 0.1 and m["complete"] is True and "package_version" in m


def _write_raw(path, **arrays):
    np.savez(path, **arrays)


def _meta(**over):
    m = {"format": "jaxsoft-dataset", "format_version": 1, "robot": "alpha0", "seed": 0, "period_s": 0.3,
         "units": {"positions": "mm", "actions": "1"}, "package_version": "0", "n_samples": 20}
    m.update(over)
    return np.array(json.dumps(m))


@pytest.mark.parametrize(
    "arrays, message",
    [
        (lambda a, p: {"positions": p, "metadata": _meta()}, r"missing arrays \['actions'\]"),
        (lambda a, p: {"actions": a, "positions": p[:-1], "metadata": _meta()}, "one row more"),
        (lambda a, p: {"actions": a[:, 0], "positions": p, "metadata": _meta()}, r"'actions' must have shape"),
        (lambda a, p: {"actions": a, "positions": np.where(np.arange(21)[:, None] == 5, np.nan, p),
                       "metadata": _meta()}, r"'positions' has 2 non-finite values \(first in row 5\)"),
        (lambda a, p: {"actions": 2 * a, "positions": p, "metadata": _meta()}, r"\[-1, 1\]"),
        (lambda a, p: {"actions": a, "positions": p, "metadata": _meta(n_samples=99)}, "n_samples = 99"),
        (lambda a, p: {"actions": a, "positions": p, "metadata": np.array("{not json")}, "not valid JSON"),
        (lambda a, p: {"actions": a, "positions": p,
                       "metadata": np.array(json.dumps({"format": "jaxsoft-dataset"}))}, "missing keys"),
    ],
)
def test_bad_files_raise_dataset_error_naming_the_problem(tmp_path, arrays, message):
    a, p = _arrays()
    path = tmp_path / "bad.npz"
    _write_raw(path, **arrays(a, p))
    with pytest.raises(DatasetError, match=message):
        load_dataset(path)


def test_wrong_robot_period_missing_and_corrupt_files(tmp_path):
    a, p = _arrays()
    path = tmp_path / "d.npz"
    save_dataset(path, a, p, robot="beta2", period_s=0.25)
    with pytest.raises(DatasetError, match="from robot 'beta2', expected 'alpha0'"):
        load_dataset(path, expected_robot="alpha0")
    with pytest.raises(DatasetError, match="period_s = 0.25, expected 0.3"):
        load_dataset(path, expected_period_s=0.3)
    with pytest.raises(DatasetError, match="no such dataset file"):
        load_dataset(tmp_path / "nope.npz")
    (tmp_path / "junk.npz").write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(DatasetError, match="not a readable"):
        load_dataset(tmp_path / "junk.npz")


def test_save_refuses_arrays_that_break_the_convention(tmp_path):
    a, p = _arrays()
    with pytest.raises(DatasetError, match="one row more"):
        save_dataset(tmp_path / "x.npz", a, p[:-2], robot="alpha0", period_s=0.3)


def test_writer_leaves_a_valid_prefix_when_cut_off(tmp_path):
    a, p = _arrays(T=25)
    path = tmp_path / "rig.npz"
    writer = DatasetWriter(path, robot="alpha0", period_s=0.3, first_position=p[0], flush_every=10)
    for t in range(25):
        writer.append(a[t], p[t + 1])
    # The run is cut off here (no close): the last flush (20 samples) is on disk and valid.
    ds = load_dataset(path, expected_robot="alpha0")
    assert ds.n_samples == 20 and ds.metadata["complete"] is False and ds.metadata["source"] == "plant"
    np.testing.assert_array_equal(ds.positions, p[:21])
    writer.close()
    ds = load_dataset(path)
    assert ds.n_samples == 25 and ds.metadata["complete"] is True
    np.testing.assert_array_equal(ds.actions, a)
    assert not list(tmp_path.glob("*.tmp"))


def test_writer_context_marks_incomplete_on_error_and_rejects_nan(tmp_path):
    a, p = _arrays(T=5)
    path = tmp_path / "w.npz"
    with pytest.raises(RuntimeError):
        with DatasetWriter(path, robot="alpha0", period_s=0.3, first_position=p[0]) as w:
            w.append(a[0], p[1])
            with pytest.raises(DatasetError, match="non-finite"):
                w.append(a[1], [np.nan, 0.0])
            raise RuntimeError("serial link lost")
    ds = load_dataset(path)
    assert ds.n_samples == 1 and ds.metadata["complete"] is False
    assert zipfile.is_zipfile(path)
