"""``jaxsoft bench``: closed-loop hybrid throughput and its baselines, as one JSON object
(docs/measurements/benchmarks.md)."""

from __future__ import annotations

import argparse
import json
import sys

from . import CLIError, check_output


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true", help="fewer ticks and repeats (a few minutes on a CPU)")
    parser.add_argument("--json", action="store_true", help="print only the JSON object (no progress lines)")
    parser.add_argument("--batches", default=None, help="comma-separated batch sizes (default 1,64,256,1024)")
    parser.add_argument("--ticks", type=int, default=None, help="control ticks per timed run (default 50; quick 10)")
    parser.add_argument("--lstm", default="4-10-128", help="LSTM layers-window-hidden (default 4-10-128)")
    parser.add_argument("--out", default=None, help="also write the JSON object to this file")
    parser.add_argument("--cpu-devices", type=int, default=None,
                        help="also time the closed loop with its robots split over this many CPU host devices (one per "
                             "core is the useful choice), as a sweep splits its variants; measured in a child "
                             "process, so every other figure and baseline keeps JAX's default single CPU device")


def run(args: argparse.Namespace) -> int:
    from ..bench._throughput import run_benchmarks

    try:
        batches = None if args.batches is None else [int(b) for b in args.batches.split(",") if b.strip()]
    except ValueError:
        raise CLIError(f"--batches must be comma-separated integers, got {args.batches!r}") from None
    if batches is not None and (not batches or min(batches) < 1):
        raise CLIError(f"--batches must be integers >= 1, got {args.batches!r}")
    if args.ticks is not None and args.ticks < 1:
        raise CLIError(f"--ticks must be >= 1, got {args.ticks}")
    if args.cpu_devices is not None and args.cpu_devices < 1:
        raise CLIError(f"--cpu-devices must be >= 1, got {args.cpu_devices}")
    from ..controllers._lstm import LSTMConfig

    LSTMConfig.from_label(args.lstm)  # a bad label fails here, before any work (ConfigError: exit 2)
    if args.out:
        check_output(args.out)
    log = None if args.json else (lambda msg: print(f"bench: {msg}", file=sys.stderr, flush=True))
    result = run_benchmarks(quick=args.quick, batches=batches, ticks=args.ticks, lstm_label=args.lstm, log=log,
                            devices=args.cpu_devices)
    text = json.dumps(result, indent=None if args.json else 2)
    print(text)
    if args.out:
        from .._io import atomic_write_text

        atomic_write_text(args.out, json.dumps(result, indent=2) + "\n")
    return 0
