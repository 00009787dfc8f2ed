"""``jaxsoft train``: train the LSTM controller on a dataset; writes ``lstm.msgpack`` and ``train.json``.

The checkpoint carries the dataset's measured working space (span, centre, side, and a subsample of its
positions for plots), which ``jaxsoft evaluate`` uses for the percentage error and the kinematics
normalisation unless told otherwise.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os

from . import CLIError, check_output

HELP = "train the LSTM controller on a dataset"
#: Positions of the dataset kept in the checkpoint to draw the working space (as dots) in figures.
WORKSPACE_POINTS = 1000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = argparse.ArgumentDefaultsHelpFormatter
    parser.formatter_class = d
    parser.add_argument("--data", required=True, help="dataset .npz (jaxsoft collect, or the rig's collect mode)")
    parser.add_argument("--out", required=True, help="output folder (lstm.msgpack, train.json)")
    parser.add_argument("--layers", type=int, default=4, help="stacked LSTM layers (Table 1: 4)")
    parser.add_argument("--window", type=int, default=10, help="previous time steps fed to the LSTM")
    parser.add_argument("--hidden", type=int, default=128, help="hidden state size")
    parser.add_argument("--dropout", type=float, default=0.1, help="dropout between LSTM layers, in [0, 1)")
    parser.add_argument("--streaming", action="store_true",
                        help="the streaming LSTM: state carried from tick to tick, one cell per layer per tick (a "
                             "tenth of the window model's cost), trained by truncated BPTT over --window ticks")
    parser.add_argument("--max-epochs", type=int, default=100, help="epoch budget")
    parser.add_argument("--patience", type=int, default=5, help="early-stopping patience in epochs")
    parser.add_argument("--batch-size", type=int, default=64, help="windows per optimiser step")
    parser.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate")
    parser.add_argument("--seed", type=int, default=0, help="seed of the initialisation, shuffling and dropout")
    parser.add_argument("--robot", default=None, help="refuse a dataset from another robot than this one")
    parser.add_argument("--allow-incomplete", action="store_true",
                        help="train on a dataset whose collection did not finish (metadata complete: false)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from .._errors import JaxsoftError
    from .._io import atomic_write_text
    from ..controllers._lstm import LSTMConfig
    from ..learn._checkpoint import save_checkpoint
    from ..learn._dataset import load_dataset
    from ..learn._train import TEST_ERROR_DEFINITION, TrainConfig, train_lstm

    check_output(args.out, folder=True)
    try:
        config = LSTMConfig(layers=args.layers, window=args.window, hidden=args.hidden, dropout=args.dropout,
                            streaming=args.streaming)
        tc = TrainConfig(lr=args.lr, batch_size=args.batch_size, max_epochs=args.max_epochs,
                         patience=args.patience, seed=args.seed)
        ds = load_dataset(args.data, expected_robot=args.robot)
        if not ds.complete and not args.allow_incomplete:
            raise CLIError(f"--data {args.data}: the collection did not finish (metadata complete: false, "
                           f"{ds.n_samples} samples); finish it, or pass --allow-incomplete to train on it")
        config = dataclasses.replace(config, obs_dim=ds.positions.shape[1], act_dim=ds.actions.shape[1])
        result = train_lstm(config, ds.positions, ds.actions, tc, progress=not args.no_progress)
    except JaxsoftError as exc:
        raise CLIError(str(exc)) from None
    os.makedirs(args.out, exist_ok=True)
    summary = result.summary()
    summary["dataset"] = {"path": os.path.abspath(args.data), **ds.metadata}
    summary["workspace"] = ds.workspace_record(WORKSPACE_POINTS)
    ck = save_checkpoint(os.path.join(args.out, "lstm.msgpack"), config, result.params, extra=summary)
    atomic_write_text(os.path.join(args.out, "train.json"), json.dumps(summary, indent=2))
    best = result.history[result.best_epoch - 1] if result.history else {}
    print(json.dumps({
        "checkpoint": str(ck),
        "config": config.label,
        "train_loss": round(float(best.get("train_loss", float("nan"))), 6),
        "val_loss": round(float(best.get("val_loss", float("nan"))), 6),
        "val_error_pct": round(result.val_error_pct, 3),
        "test_error_pct": round(result.test_error_pct, 3),
        "test_error_definition": TEST_ERROR_DEFINITION,
        "best_epoch": result.best_epoch,
        "epochs_run": result.epochs_run,
        "train_time_s": round(result.train_time_s, 1),
        "workspace_side": round(summary["workspace"]["side"], 3),
    }))
    return 0
