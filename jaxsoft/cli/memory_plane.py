"""``jaxsoft memory-plane [--quick] [--robot twin.json] [--line-scales V] [--relaxation-scales V] [--json]
[--out DIR]``: which physics makes the LSTM necessary. Over a plane of the pneumatic line's response-time scale
and the body's relaxation, every cell's source robot gets its fingerprint and its own LSTM, and the cell's
variants run K alone, the LSTM alone, every fixed w and the adaptive hybrid (docs/memory_sweep.md). The run is
written cell by cell into ``--out``; the same command again resumes it."""

from __future__ import annotations

import argparse
import json
import os

from . import CLIError, check_output

HELP = "which physics makes the LSTM necessary: the line's lag x the body's relaxation, K, LSTM, w grid, adaptive"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true",
                        help="the whole protocol at smoke size (2 x 2 cells, 3 variants, a small LSTM; a few minutes)")
    parser.add_argument("--out", default=os.path.join("runs", "memory_plane"),
                        help="results folder (created; an existing run of the same configuration is resumed; "
                             "default runs/memory_plane)")
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object on stdout")
    parser.add_argument("--robot", default=None, metavar="ROBOT.json",
                        help="a robot file of the line model (jaxsoft identify --model line's twin.json) as the "
                             "source; default alpha0 of the built-in four-chamber plant")
    parser.add_argument("--line-scales", default=None, metavar="VALUES",
                        help="response-time scales s of the pneumatic line (list or START:STOP:COUNT; default "
                             "0.125,0.25,0.5,1,2)")
    parser.add_argument("--relaxation-scales", default=None, metavar="VALUES",
                        help="scales r of the relaxing stiffness (0 = elastic; default 0,0.5,1,2,4)")
    parser.add_argument("--variants", type=int, default=None, help="robots of the mold per cell (default 64)")
    parser.add_argument("--samples", type=int, default=None,
                        help="samples of each cell's training walk (default 20000, the paper's)")
    parser.add_argument("--lstm", default=None, help="the cells' LSTM Table 1 label (default 4-10-128-0.1)")
    parser.add_argument("--max-epochs", type=int, default=None,
                        help="training budget in epochs (default 100, early stopping with patience 5)")
    parser.add_argument("--w", "--weights", dest="weights", default=None,
                        help="the fixed w grid, holding 0 and 1 (default 0:1:11)")
    parser.add_argument("--trajectories", default=None, help="comma-separated (default A,B)")
    parser.add_argument("--trials", type=int, default=None, help="trials per robot, w and trajectory (default 1)")
    parser.add_argument("--targets", type=int, default=None, help="targets per trajectory (default 400)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--networks-from", default=None, metavar="DIR",
                        help="take the cells' fingerprints and LSTMs from the run in DIR instead of training them "
                             "(its plant, scales, samples, LSTM, epochs and seed must be this run's; variants, "
                             "w grid, trajectories and trials may differ)")
    parser.add_argument("--no-plot", action="store_true")


def config_from_args(args: argparse.Namespace):
    from .._errors import ConfigError
    from .._values import parse_values
    from ..studies.memory_plane import QUICK, MemoryPlaneConfig
    from ..studies.sweep import parse_weights

    fields = dict(QUICK) if args.quick else {}
    if args.robot is not None:
        if not os.path.isfile(args.robot):
            raise ConfigError(f"--robot {args.robot}: no such file")
        fields["plant"] = os.path.abspath(args.robot)
    if args.line_scales is not None:
        fields["line_scales"] = parse_values(args.line_scales, "--line-scales", low=0.0, strict_low=True)
    if args.relaxation_scales is not None:
        fields["relaxation_scales"] = parse_values(args.relaxation_scales, "--relaxation-scales", low=0.0)
    if args.weights is not None:
        fields["weights"] = parse_weights(args.weights)
    if args.trajectories is not None:
        fields["trajectories"] = tuple(t.strip() for t in args.trajectories.split(",") if t.strip())
    for flag, field in (("variants", "variants"), ("samples", "samples"), ("lstm", "lstm"),
                        ("max_epochs", "max_epochs"), ("trials", "trials"), ("targets", "n_targets")):
        if getattr(args, flag) is not None:
            fields[field] = getattr(args, flag)
    fields["quick"] = bool(args.quick)
    fields["seed"] = int(args.seed)
    return MemoryPlaneConfig(**fields)


def run(args: argparse.Namespace) -> int:
    from .._errors import JaxsoftError
    from ..studies.memory_plane import plane_markdown, run_memory_plane, write_outputs

    check_output(args.out, folder=True)
    try:
        config = config_from_args(args)
        raw = run_memory_plane(config, args.out, networks_from=args.networks_from)
        result = write_outputs(raw, args.out, plot=not args.no_plot)
    except OSError as exc:
        raise CLIError(f"--out {args.out!r}: {exc.strerror or exc}") from None
    except JaxsoftError as exc:
        raise CLIError(str(exc)) from None
    print(json.dumps(result) if args.json else plane_markdown(result["summary"]))
    return 0
