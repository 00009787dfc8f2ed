"""``jaxsoft identify``: fit the four-chamber plant's physical parameters to a dataset (a digital twin), with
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
    parser.add_argument("--model", choices=("memory", "quasi_static"), default="memory",
                        help="plant model to fit (default memory)")
    parser.add_argument("--quick", action="store_true", help="small sizes (a first look, tests)")
    parser.add_argument("--no-lstm", action="store_true", help="skip the LSTM forward model baseline")
    parser.add_argument("--name", default="twin", help="the twin's name in twin.json (default twin)")
    parser.add_argument("--json", action="store_true", help="print identify.json's content instead of the report")


def run(args: argparse.Namespace) -> int:
    check_output(args.out, folder=True)
    data = Path(args.data)
    if not data.is_file():
        raise CLIError(f"--data {data}: no such file; give a dataset written by jaxsoft collect or jaxsoft import")
    from ..identify import FULL, QUICK, identify, write_outputs
    from ..identify._fit import check_data
    from ..learn._dataset import load_dataset

    ds = load_dataset(data)
    check_data(ds.positions, ds.actions, ds.period_s, args.model, QUICK if args.quick else FULL)  # before any work
    t0 = time.perf_counter()
    say = (lambda s: None) if args.json else (
        lambda s: print(f"[{time.perf_counter() - t0:7.1f} s] {s}", file=sys.stderr, flush=True))
    say(f"{data.name}: {ds.n_samples} samples at {ds.period_s:g} s, {ds.actions.shape[1]} actions")
    result = identify(ds.positions, ds.actions, period_s=ds.period_s, model=args.model, quick=args.quick,
                      baselines=not args.no_lstm, log=say)
    command = "jaxsoft identify " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if sys.argv[1:2] == ["identify"] else None
    files = write_outputs(result, args.out, data_path=str(data), command=command, name=args.name)
    if args.json:
        print(json.dumps(json.loads(Path(files["identify.json"]).read_text()), indent=2))
    else:
        print(Path(files["report.md"]).read_text())
        print(f"wrote {', '.join(files.values())} in {time.perf_counter() - t0:.0f} s")
    return 0
