"""``jaxsoft identify``: fit the pneumatic plant's physical parameters to a dataset (a digital twin), with
the parameters the data cannot inform and baselines on the same held-out split."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

from . import CLIError, check_output

HELP = "fit the plant's physical parameters to a dataset: a digital twin (twin.json) and its report"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", required=True, metavar="DATA.npz",
                        help="a jaxsoft dataset (jaxsoft collect or jaxsoft import)")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="output folder: twin.json, identify.json, report.md, heldout.png")
    parser.add_argument("--model", choices=("line", "memory", "quasi_static"), default="memory",
                        help="plant model to fit (default memory; line: with the pneumatic line's lag and a third "
                             "relaxation branch, three more parameters)")
    parser.add_argument("--quick", action="store_true", help="small sizes (a first look, tests)")
    parser.add_argument("--starts", default=None, metavar="F,F,...",
                        help="start the fit from the base robot with its valve conductance times each factor (e.g. "
                             "1,0.5,2 when the rig's pneumatics may be twice as fast or slow), a few solver steps "
                             "from each, then on from the best; default one start")
    parser.add_argument("--no-lstm", action="store_true", help="skip the LSTM forward model baseline")
    parser.add_argument("--name", default="twin", help="the twin's name in twin.json (default twin)")
    parser.add_argument("--json", action="store_true", help="print identify.json's content instead of the report")
    parser.add_argument("--chambers", default=None, metavar="DEG,DEG,...",
                        help="the robot's chamber angles around its body (degrees, in the order of its chamber "
                             "parameters); default: the paper's 0,90,180,270 for 2 actions, else one chamber per "
                             "action evenly spaced (3 actions: 0,120,240)")
    parser.add_argument("--chamber-rule", choices=("pairs", "each"), default=None,
                        help="'each': one action per chamber (default for --chambers); 'pairs': one action per "
                             "opposite pair, its sign choosing the chamber (the paper's rule)")


def parse_layout(chambers: str | None, rule: str | None, n_actions: int):
    """The ``ChamberLayout`` of ``--chambers`` / ``--chamber-rule`` for data of ``n_actions`` actuators."""
    from .._errors import ParameterError
    from ..identify._fit import default_layout
    from ..plants._pneumatic import ChamberLayout

    if chambers is None:
        if rule is None:
            return default_layout(n_actions)
        # evenly spaced: 2 actions under 'pairs' are the paper's four chambers
        return ChamberLayout.evenly(2 * n_actions if rule == "pairs" else n_actions, rule)
    try:
        angles = tuple(float(v) for v in chambers.split(",") if v.strip())
    except ValueError:
        raise CLIError(f"--chambers must be comma-separated angles in degrees, got {chambers!r}") from None
    try:
        return ChamberLayout(angles, rule or "each")
    except ParameterError as exc:
        raise CLIError(f"--chambers {chambers}: {exc}") from None


def run(args: argparse.Namespace) -> int:
    check_output(args.out, folder=True)
    data = Path(args.data)
    if not data.is_file():
        raise CLIError(f"--data {data}: no such file; give a dataset written by jaxsoft collect or jaxsoft import")
    from ..identify import FULL, QUICK, identify, write_outputs
    from ..identify._fit import check_data
    from ..learn._dataset import load_dataset

    ds = load_dataset(data)
    layout = parse_layout(args.chambers, args.chamber_rule, ds.actions.shape[1])
    config = QUICK if args.quick else FULL
    if args.starts is not None:
        import dataclasses

        from .._values import parse_values

        config = dataclasses.replace(config, start_valve_scales=tuple(
            parse_values(args.starts, "--starts", low=0.0, strict_low=True)))
        from ..identify._fit import _check_starts

        _check_starts(config)
    # before any work
    check_data(ds.positions, ds.actions, ds.period_s, args.model, config, layout)
    t0 = time.perf_counter()
    say = (lambda s: None) if args.json else (
        lambda s: print(f"[{time.perf_counter() - t0:7.1f} s] {s}", file=sys.stderr, flush=True))
    say(f"{data.name}: {ds.n_samples} samples at {ds.period_s:g} s, {ds.actions.shape[1]} actions; "
        f"plant: {layout.describe()}")
    result = identify(ds.positions, ds.actions, period_s=ds.period_s, model=args.model, quick=args.quick,
                      config=config, baselines=not args.no_lstm, layout=layout, log=say)
    command = "jaxsoft identify " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if sys.argv[1:2] == ["identify"] else None
    files = write_outputs(result, args.out, data_path=str(data), command=command, name=args.name)
    if args.json:
        print(json.dumps(json.loads(Path(files["identify.json"]).read_text()), indent=2))
    else:
        print(Path(files["report.md"]).read_text())
        print(f"wrote {', '.join(files.values())} in {time.perf_counter() - t0:.0f} s")
    return 0
