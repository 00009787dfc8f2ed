"""The host-plant seam: a plain-numpy plant goes from nothing to a closed-loop figure through
``jaxsoft collect --plant``, ``jaxsoft train`` and ``jaxsoft evaluate``; bad plant specs and misbehaving
plants get errors that name the plant."""

import json
import os

import numpy as np
import pytest

from jaxsoft._errors import PlantError
from jaxsoft.cli import main
from jaxsoft.learn._dataset import load_dataset
from jaxsoft.plants._host import load_plant, parse_plant_args, read_plant_config
from jaxsoft.plants._trajectories import scaled_trajectory, trajectory, trajectory_from_csv

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SPEC = f"{HERE}/_host_plants.py:LagPlant"


@pytest.mark.slow
def test_collect_train_evaluate_end_to_end(tmp_path, capsys):
    data, run, ev = tmp_path / "lag.npz", tmp_path / "run", tmp_path / "eval"
    assert main(["collect", "--plant", SPEC, "--plant-arg", "lag=0.7", "--samples", "400", "--out", str(data),
                 "--no-progress"]) == 0
    ds = load_dataset(data)
    assert ds.complete and ds.n_samples == 400 and ds.period_s == 0.25 and ds.metadata["source"] == f"plant:{SPEC}"
    ws = ds.workspace
    np.testing.assert_allclose(ws["min"], ds.positions.min(0)) and np.testing.assert_allclose(ws["max"], ds.positions.max(0))
    np.testing.assert_allclose(ws["centre"], (ds.positions.min(0) + ds.positions.max(0)) / 2)
    assert ws["side"] == pytest.approx(np.ptp(ds.positions, axis=0).max()) and ws["side"] > 20
    assert main(["train", "--data", str(data), "--out", str(run), "--layers", "1", "--hidden", "8",
                 "--window", "3", "--max-epochs", "1", "--no-progress"]) == 0
    train_summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert np.isfinite(train_summary["train_loss"]) and np.isfinite(train_summary["val_loss"])
    assert train_summary["workspace_side"] == pytest.approx(ws["side"], abs=1e-3)
    for controller in ("kinematics", "hybrid", "adaptive"):
        assert main(["evaluate", "--plant", SPEC, "--checkpoint", str(run / "lstm.msgpack"), "--controller",
                     controller, "--w", "0.5", "--trajectory", "B", "--targets", "60", "--json", "--out", str(ev),
                     "--no-progress"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["controller"] == controller and out["plant"] == SPEC and out["n_targets"] == 60
        assert out["workspace"]["source"] == "checkpoint" and out["workspace"]["side"] == pytest.approx(ws["side"])
        assert np.isfinite(out["mean"]) and out["std"] >= 0
        with np.load(ev / "run.npz") as z:
            err = 100 * np.linalg.norm(z["positions"] - z["targets"], axis=1) / ws["side"]
            np.testing.assert_allclose(z["errors_pct"], err, rtol=1e-5)
            assert out["mean"] == pytest.approx(err.mean(), rel=1e-5)
        assert (ev / "trace.png").stat().st_size > 5000
    # the kinematics controller alone tracks a lagged linear plant closely inside its working space
    # (about 60 mm around (20, -10) mm; measured 1.0 %)
    assert main(["evaluate", "--plant", SPEC, "--controller", "kinematics", "--trajectory", "A", "--targets", "200",
                 "--workspace-side", "60", "--workspace-centre", "20", "-10", "--json", "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out)["mean"] < 2.0


def test_the_percent_error_uses_the_plants_working_space_not_the_papers(tmp_path, capsys):
    args = ["evaluate", "--plant", SPEC, "--controller", "kinematics", "--trajectory", "A", "--targets", "50",
            "--workspace-centre", "20", "-10", "--json", "--no-progress"]
    assert main(args + ["--workspace-side", "60"]) == 0
    a = json.loads(capsys.readouterr().out)
    assert main(args + ["--workspace-side", "120"]) == 0
    b = json.loads(capsys.readouterr().out)
    assert a["workspace"]["side"] == 60 and b["workspace"]["side"] == 120 and a["mean"] != b["mean"]


def test_trajectories_scale_to_a_working_space(tmp_path):
    ref = trajectory("A", 50)
    moved = scaled_trajectory("A", 50, 2 * 60.94, [100.0, -5.0])
    np.testing.assert_allclose(moved, 2 * ref + np.array([100.0, -5.0]), rtol=1e-5, atol=1e-4)
    csv = tmp_path / "t.csv"
    csv.write_text("x,y\n1,2\n3,4\n5,6\n")
    np.testing.assert_array_equal(trajectory_from_csv(csv, 2), [[1, 2], [3, 4], [5, 6]])
    csv.write_text("1,2\n3\n")
    with pytest.raises(Exception, match="different numbers of columns"):
        trajectory_from_csv(csv)


@pytest.mark.parametrize("spec, match", [
    ("no_such_module_xyz:Plant", "cannot import module 'no_such_module_xyz'"),
    (f"{HERE}/_host_plants.py:Missing", "has no attribute 'Missing'"),
    (f"{HERE}/nope.py:Plant", "no such file"),
    ("justaname", "give MODULE:CLASS"),
    (f"{HERE}/_host_plants.py:NoStep", r"missing \['step'\]"),
])
def test_bad_plant_specs_name_the_plant(spec, match):
    with pytest.raises(PlantError, match=match) as exc:
        load_plant(spec)
    assert spec in str(exc.value)


def test_wrong_arguments_and_misbehaving_plants():
    with pytest.raises(PlantError, match="do not fit its signature"):
        load_plant(SPEC, {"no_such_argument": 1})
    plant = load_plant(f"{HERE}/_host_plants.py:NaNAfter", {"bad_tick": 2})
    plant.reset()
    plant.step([0.1, 0.1])
    with pytest.raises(PlantError, match=r"NaNAfter.*non-finite observation"):
        plant.step([0.1, 0.1])
    bad = load_plant(f"{HERE}/_host_plants.py:WrongShape")
    bad.reset()
    with pytest.raises(PlantError, match=r"WrongShape.*shape \(3,\), expected \(2,\)"):
        bad.step([0.0, 0.0])
    with load_plant(SPEC) as p:
        inner = p.plant
    assert inner.closed


def test_plant_args_and_config_files(tmp_path):
    assert parse_plant_args(["lag=0.5", "name=rod1", "sizes=[1, 2]"]) == {"lag": 0.5, "name": "rod1", "sizes": [1, 2]}
    with pytest.raises(PlantError, match="KEY=VALUE"):
        parse_plant_args(["lag"])
    toml = tmp_path / "p.toml"
    toml.write_text("lag = 0.5\ngain_mm = 20.0\n")
    assert read_plant_config(toml) == {"lag": 0.5, "gain_mm": 20.0}
    bad = tmp_path / "p.json"
    bad.write_text("[1, 2]")
    with pytest.raises(PlantError, match="table of keyword arguments"):
        read_plant_config(bad)


def test_collect_cli_errors(tmp_path, capsys):
    assert main(["collect", "--plant", f"{HERE}/_host_plants.py:NaNAfter", "--samples", "10",
                 "--out", str(tmp_path / "x.npz"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "NaNAfter" in err and "non-finite" in err and len(err.strip().splitlines()) == 1
    # the partial file that was written is marked unfinished, and train refuses it without the flag
    ds = load_dataset(tmp_path / "x.npz")
    assert not ds.complete
    assert main(["train", "--data", str(tmp_path / "x.npz"), "--out", str(tmp_path / "r"), "--no-progress"]) == 2
    assert "did not finish" in capsys.readouterr().err
