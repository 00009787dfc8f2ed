"""``jaxsoft controllers [--quick] [--json] [--out DIR] [--plant-models line,quasi_static]``: every
controller on every robot (the table, the K fit / window study with Table 4's switch runs, the Jacobian rate
study) on each plant model, and the cost per step."""

from __future__ import annotations

import argparse
import json
import os

from . import CLIError

HELP = "compare every controller (LSTM, GRU, K, Jacobian, ARX, hybrids, CC) on every robot"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true", help="reduced smoke version (small networks, one trial)")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object on stdout")
    parser.add_argument("--out", default=None,
                        help="folder for controllers.json, controllers.md and the networks' checkpoints "
                             "(<model>/lstm.msgpack, <model>/streaming_lstm.msgpack, <model>/gru.msgpack)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--samples", type=int, default=None, help="alpha0 samples for training (default 20000)")
    parser.add_argument("--lstm", default=None, help="LSTM as a Table 1 label (default 4-10-128-0.1)")
    parser.add_argument("--gru", default=None, help="GRU label (default gru-4-10-128-0.1)")
    parser.add_argument("--stream", default=None,
                        help="streaming LSTM label (default stream-4-10-128-0.1: its state carried from tick to tick)")
    parser.add_argument("--max-epochs", type=int, default=None)
    parser.add_argument("--trials", type=int, default=None)
    parser.add_argument("--sections", default=None, help="comma-separated subset of table,window,rate,cost")
    from ..plants._pneumatic import MODELS

    parser.add_argument("--plant-models", default=None, metavar="MODELS",
                        help=f"comma-separated four-chamber plant models to run every section but the cost on, "
                             f"each with its own data, networks and CC (from {', '.join(MODELS)}; "
                             f"default {','.join(MODELS)})")


def run(args: argparse.Namespace) -> int:
    from .._errors import JaxsoftError
    from ..studies._controllers_report import format_controllers_report
    from ..studies._controllers_study import ControllersStudyConfig, run_controllers_study

    overrides = {"seed": args.seed}
    for flag, field in (("samples", "n_samples"), ("lstm", "lstm"), ("gru", "gru"), ("stream", "stream"), ("max_epochs", "max_epochs"),
                        ("trials", "trials")):
        if getattr(args, flag) is not None:
            overrides[field] = getattr(args, flag)
    if args.sections:
        overrides["sections"] = tuple(s.strip() for s in args.sections.split(",") if s.strip())
    if args.plant_models is not None:
        overrides["plant_models"] = tuple(m.strip() for m in args.plant_models.split(",") if m.strip())
    try:
        config = (ControllersStudyConfig.quick_config(**overrides) if args.quick
                  else ControllersStudyConfig(**overrides))
        if args.out:
            os.makedirs(args.out, exist_ok=True)
        result = run_controllers_study(config, checkpoint_dir=args.out)
    except OSError as exc:
        raise CLIError(f"--out {args.out!r}: {exc.strerror or exc}") from None
    except JaxsoftError as exc:
        raise CLIError(str(exc)) from None
    report = format_controllers_report(result)
    if args.out:
        from .._io import atomic_write_text

        atomic_write_text(os.path.join(args.out, "controllers.json"), json.dumps(result, indent=2))
        atomic_write_text(os.path.join(args.out, "controllers.md"), report)
    print(json.dumps(result) if args.json else report)
    return 0
