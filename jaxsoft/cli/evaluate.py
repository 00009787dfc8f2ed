"""``jaxsoft evaluate``: one closed-loop run of a controller on a plant outside JAX, along trajectory A, B or
a CSV of targets; the error in percent of the plant's working space, and a trace figure.

    jaxsoft evaluate --plant my_sim.py:MyPlant --checkpoint runs/lstm/lstm.msgpack --controller hybrid \\
        --w 0.3 --trajectory A --json --out runs/eval
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from . import CLIError, check_output
from .collect import add_plant_arguments, load_plant_from_args

HELP = "run a controller on a plant outside JAX along a trajectory (error % of the plant's working space)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..learn._host_plant import CONTROLLER_KINDS

    parser.formatter_class = argparse.ArgumentDefaultsHelpFormatter
    add_plant_arguments(parser, required=True)
    parser.add_argument("--checkpoint", default=None, help="LSTM checkpoint (jaxsoft train on the plant's data); "
                        "needed by lstm, hybrid and adaptive, and gives the working space")
    parser.add_argument("--controller", choices=CONTROLLER_KINDS, default="hybrid", help="which controller: the LSTM, the kinematics controller, the hybrid with --w, or the adaptive hybrid "
                             "(its weight follows the two controllers' evidence; --w is not used)")
    parser.add_argument("--w", default="0.1", help="the hybrid's weight of the kinematics action, in [0, 1]")
    parser.add_argument("--trajectory", default="A", help="A, B (resized to the working space) or a CSV file "
                        "of targets, one row per tick")
    parser.add_argument("--targets", type=int, default=400, help="targets of trajectory A or B")
    parser.add_argument("--data", default=None, help="a dataset of the plant: its working space (without "
                        "--checkpoint) and the dots of the figure")
    parser.add_argument("--workspace-side", type=float, default=None,
                        help="override the working-space side (plant units; default from --checkpoint/--data)")
    parser.add_argument("--workspace-centre", type=float, nargs="+", default=None,
                        help="override the working-space centre (one value per coordinate)")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument("--out", default=None, help="folder for evaluation.json, the run's arrays and trace.png")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _targets(args, workspace: dict, obs_dim: int):
    from ..plants._trajectories import TRAJECTORY_NAMES, scaled_trajectory, trajectory_from_csv

    if args.trajectory in TRAJECTORY_NAMES:
        if obs_dim != 2:
            raise CLIError(f"trajectory {args.trajectory} is 2-D; the plant has {obs_dim} coordinates: give a CSV")
        return scaled_trajectory(args.trajectory, args.targets, workspace["side"], workspace["centre"])
    if not os.path.isfile(args.trajectory):
        raise CLIError(f"--trajectory: {args.trajectory!r} is neither {' / '.join(TRAJECTORY_NAMES)} nor a file")
    return trajectory_from_csv(args.trajectory, obs_dim)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from .._errors import JaxsoftError
    from .._io import atomic_write, atomic_write_text
    from ..learn._checkpoint import load_checkpoint
    from ..learn._dataset import load_dataset
    from ..learn._host_plant import evaluate_host_plant, plot_evaluation, resolve_workspace

    from ..controllers._registry import parse_w

    args.w = parse_w(args.w, "--w", single=True)
    if (args.workspace_side is None) != (args.workspace_centre is None):
        raise CLIError("--workspace-side and --workspace-centre go together")
    if args.out:
        check_output(args.out, folder=True)
    try:
        lstm, extra = None, None
        if args.checkpoint:
            config, params, extra = load_checkpoint(args.checkpoint)
            lstm = (config, params)
        dataset = load_dataset(args.data) if args.data else None
        workspace = resolve_workspace(side=args.workspace_side, centre=args.workspace_centre,
                                      checkpoint_extra=extra, dataset=dataset)
        with load_plant_from_args(args) as plant:
            obs_dim = plant.reset().shape[0]
            if len(workspace["centre"]) != obs_dim:
                raise CLIError(f"the working-space centre has {len(workspace['centre'])} coordinates, the plant "
                               f"{obs_dim}")
            targets = _targets(args, workspace, obs_dim)
            result = evaluate_host_plant(plant, targets, kind=args.controller, workspace=workspace, lstm=lstm,
                                         w=args.w, progress=not args.no_progress)
    except JaxsoftError as exc:
        raise CLIError(str(exc)) from None
    summary = {
        "plant": args.plant, "controller": args.controller, "w": args.w if args.controller == "hybrid" else None,
        "checkpoint": args.checkpoint, "trajectory": args.trajectory, "n_targets": int(len(result["targets"])),
        "mean": result["error_pct"]["mean"], "std": result["error_pct"]["std"],
        "units": "percent of the plant's working-space side",
        "workspace": {k: workspace[k] for k in ("side", "centre", "source")},
        "warmup_s": round(result["warmup_s"], 3), "step_ms": {k: round(v, 3) for k, v in result["step_ms"].items()},
    }
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        atomic_write(os.path.join(args.out, "run.npz"), lambda f: np.savez(
            f, **{k: result[k] for k in ("positions", "targets", "actions", "errors_pct")}))
        if obs_dim == 2:
            title = f"{args.controller}, {os.path.basename(args.trajectory)}: {summary['mean']:.2f} %"
            summary["figure"] = str(plot_evaluation(os.path.join(args.out, "trace.png"), result, workspace, title))
        atomic_write_text(os.path.join(args.out, "evaluation.json"), json.dumps(summary, indent=2))
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{args.controller} on {args.plant}, trajectory {args.trajectory}: {summary['mean']:.2f} +- "
              f"{summary['std']:.2f} % of the working space (side {workspace['side']:.3g}, from the "
              f"{workspace['source']})", file=sys.stdout)
    return 0
