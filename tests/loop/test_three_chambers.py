"""A three-chamber, three-action robot end to end through the commands a user runs: a robot file of its
layout, ``collect``, ``train``, then ``sweep --plant ROBOT.json`` with the hybrid (the LSTM with three actions
and a 2 x 3 kinematics matrix solved in the least-norm sense), the kinematics controller alone, and the
population of its mold around it."""

import json

import jax
import numpy as np
import pytest

import jaxsoft
from _optimised import run_jaxsoft
from jaxsoft.cli import main
from jaxsoft.plants._robot_file import save_robot


@pytest.fixture(scope="module")
def arm3(tmp_path_factory):
    """A three-chamber robot file (chambers at 30, 150, 270 degrees, one action each), a 1500-sample dataset
    collected from it through the CLI, the file completed with the working space that dataset spans, and a small
    LSTM trained on it."""
    tmp = tmp_path_factory.mktemp("arm3")
    layout = jaxsoft.ChamberLayout.evenly(3, start_deg=30.0)
    params = jaxsoft.nominal_robot(3)
    robot = tmp / "arm3.json"
    save_robot(robot, params, name="arm3", layout=layout)
    data = tmp / "arm3.npz"
    assert main(["collect", "--robot", str(robot), "--samples", "1500", "--out", str(data), "--no-progress"]) == 0
    save_robot(robot, params, name="arm3", layout=layout, workspace=jaxsoft.load_dataset(data).workspace)
    ckpt_dir = tmp / "lstm"
    assert main(["train", "--data", str(data), "--out", str(ckpt_dir), "--layers", "1", "--window", "5",
                 "--hidden", "16", "--dropout", "0", "--max-epochs", "4", "--no-progress"]) == 0
    return tmp, robot, data, ckpt_dir / "lstm.msgpack"


@pytest.mark.slow
def test_collect_and_train_take_three_actions(arm3):
    _, _, data, ckpt = arm3
    ds = jaxsoft.load_dataset(data)
    assert ds.actions.shape == (1500, 3) and ds.positions.shape == (1501, 2) and ds.robot == "arm3"
    # the random walk visits every chamber's side of the working space
    assert ds.workspace["side"] > 20.0
    config, _, _ = jaxsoft.load_checkpoint(ckpt)
    assert (config.obs_dim, config.act_dim) == (2, 3)


@pytest.mark.slow
def test_sweep_on_the_robot_file_runs_the_hybrid_with_three_actions(arm3):
    tmp, robot, _, ckpt = arm3
    out = tmp / "sweep"
    # 150 ticks of closed loop run for a while: in a child process with optimised code (tests/_optimised.py)
    proc = run_jaxsoft(["sweep", "--plant", robot, "--checkpoint", ckpt, "--w", "0,1", "--variants", "1",
                        "--trajectories", "A", "--targets", "150", "--trials", "1", "--out", out, "--no-progress",
                        "--no-plot"])
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["finished"] and report["variants"] == 2  # the robot itself, then one of its mold
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["populations"]) == {"arm3", "variant"}
    errors = dict(zip(("0", "1"), summary["populations"]["arm3"]["error_mean_pct_by_w"]))
    assert summary["weights"] == [0.0, 1.0] and all(np.isfinite(v) and v > 0 for v in errors.values())
    # the kinematics controller alone (w = 1) tracks: far below the error of staying at the rest position (the
    # plant's origin: chambers vented, body straight)
    targets = jaxsoft.plant_entry(str(robot)).target_array(["A"], 150)
    still = float(np.mean(100 * np.linalg.norm(targets, axis=-1) / jaxsoft.plant_entry(str(robot)).workspace))
    assert errors["1"] < 0.6 * still, (errors, still)


@pytest.mark.slow
def test_a_three_action_checkpoint_on_the_papers_plant_is_refused(arm3, capsys):
    tmp, _, _, ckpt = arm3
    rc = main(["sweep", "--checkpoint", str(ckpt), "--robots", "alpha0", "--targets", "10", "--trials", "1",
               "--out", str(tmp / "refused"), "--no-progress", "--no-plot"])
    assert rc != 0
    assert "3" in capsys.readouterr().err
    assert not (tmp / "refused" / "summary.json").exists()


@pytest.mark.slow
def test_adapt_on_the_robot_file_runs_the_adaptive_hybrid_with_three_actions(arm3):
    tmp, robot, _, ckpt = arm3
    out = tmp / "adapt"
    proc = run_jaxsoft(["adapt", "--quick", "--plant", robot, "--checkpoint", ckpt, "--variants", "1",
                        "--targets", "30", "--parts", "eval", "--json", "--no-progress", "--out", out])
    result = json.loads(proc.stdout)
    assert set(result["per_robot"]) == {"arm3"}  # per named robot: the robot itself (its variants are pooled)
    assert result["oracle"]["mean"] <= result["best_fixed"]["mean"] + 1e-9  # hindsight can only help
    assert all(np.isfinite(result[k]["mean"]) for k in ("adaptive", "best_fixed", "lstm"))
    assert len(result["w_trace"]["w"]) == 30
