import json

import numpy as np

from jaxsoft.learn._checkpoint import load_checkpoint
from jaxsoft.learn._dataset import save_dataset
from jaxsoft.controllers._lstm import LSTMConfig
from jaxsoft.cli import main

from _synthetic import synthetic_run


def _dataset(tmp_path, robot="alpha0"):
    actions, positions = synthetic_run(900, seed=0)
    path = tmp_path / "d.npz"
    save_dataset(path, actions, positions, robot=robot, period_s=0.3, seed=0)
    return path


# Same shapes and optimiser settings as tests/learn/test_train.py, so a shared process reuses the compiled epoch.
TINY_ARGS = ["--layers", "1", "--window", "3", "--hidden", "16", "--dropout", "0.1", "--max-epochs", "6",
             "--patience", "2", "--batch-size", "32", "--lr", "3e-3", "--seed", "0", "--no-progress"]


def test_cli_train_writes_checkpoint_and_summary(tmp_path, capsys):
    data = _dataset(tmp_path)
    out = tmp_path / "run"
    assert main(["train", "--data", str(data), "--out", str(out), *TINY_ARGS]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["config"] == "1-3-16-0.1" and "divided by the actuation range 2" in line["test_error_definition"]
    config, params, extra = load_checkpoint(out / "lstm.msgpack", expected_config=LSTMConfig(1, 3, 16, 0.1))
    summary = json.loads((out / "train.json").read_text())
    assert summary["dataset"]["robot"] == "alpha0" and summary["epochs_run"] == len(summary["history"])
    assert extra["test_error_pct"] == summary["test_error_pct"]
    assert np.isclose(summary["test_error_pct"], line["test_error_pct"], atol=1e-3)  # the line rounds to 3 digits


def test_cli_train_user_errors(tmp_path, capsys):
    data = _dataset(tmp_path, robot="beta1")
    assert main(["train", "--data", str(tmp_path / "none.npz"), "--out", str(tmp_path / "o")]) == 2
    assert "no such dataset file" in capsys.readouterr().err
    assert main(["train", "--data", str(data), "--out", str(tmp_path / "o"), "--robot", "alpha0"]) == 2
    assert "from robot 'beta1', expected 'alpha0'" in capsys.readouterr().err
    assert main(["train", "--data", str(data), "--out", str(tmp_path / "o"), "--dropout", "1.5"]) == 2
    assert "'dropout' must be in [0, 1)" in capsys.readouterr().err
