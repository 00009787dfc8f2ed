"""``jaxsoft interchange [--quick] [--variants N] [--plant-model M | --robot twin.json] [--json] [--out DIR]``:
for every robot of a population, each shared controller's error divided by that of a controller trained on
that robot's own data (docs/interchange.md). The run is written chunk by chunk into ``--out``; the same
command again resumes it."""

from __future__ import annotations

import argparse
import json
import os

from . import CLIError, check_output

HELP = "interchangeability ratio of shared controllers against robot-specific ones, over a whole population"

def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..plants._pneumatic import MODELS

    parser.add_argument("--quick", action="store_true",
                        help="the whole protocol at smoke size (6 robots, small networks; a few minutes)")
    parser.add_argument("--out", default=os.path.join("runs", "interchange"),
                        help="results folder (created; an existing run of the same configuration is resumed; "
                             "default runs/interchange)")
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object on stdout")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--plant-model", default="default", metavar="M",
                       help=f"four-chamber plant model ({', '.join(MODELS)} or default, the line model): the "
                            "population is drawn around alpha0")
    where.add_argument("--robot", default=None, metavar="ROBOT.json",
                       help="a robot file (jaxsoft identify's twin.json): the population is drawn around it, in "
                            "its own plant and working space")
    parser.add_argument("--variants", type=int, default=None, help="robots of the population (default 256)")
    parser.add_argument("--samples", type=int, default=None, help="samples per robot for every network (default 20000, the paper's)")
    parser.add_argument("--lstm", default=None, help="the networks' Table 1 label (default 4-10-128-0.1)")
    parser.add_argument("--max-epochs", type=int, default=None, help="training budget in epochs (default 100, early stopping with patience 5)")
    parser.add_argument("--pooled", default=None,
                        help="pool sizes M of the domain-randomised LSTMs, comma-separated (default 1,4,16,64)")
    parser.add_argument("--no-gru", action="store_true", help="leave out the GRUs (GRU + K and each robot's own)")
    parser.add_argument("--finetune-steps", type=int, default=None,
                        help="Adam steps of the source's LSTM fine-tuned through the pooled robots (default 30, "
                             "jaxsoft adapt's; 0: no fine-tuned controllers)")
    parser.add_argument("--trials", type=int, default=None, help="trials per robot and trajectory (default 3)")
    parser.add_argument("--targets", type=int, default=None, help="targets per trajectory (default 400)")
    parser.add_argument("--robot-chunk", type=int, default=None,
                        help="robots trained and run together, written as one chunk (default 32)")
    parser.add_argument("--run-chunk", type=int, default=None,
                        help="closed-loop runs per compiled call (memory knob; default 64, thousands on a GPU)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-plot", action="store_true")


def config_from_args(args: argparse.Namespace):
    from .._errors import ConfigError
    from ..plants._pneumatic import MODELS, resolve_model
    from ..studies.interchange import PLANT_OF_MODEL, QUICK, InterchangeConfig

    fields = dict(QUICK) if args.quick else {}
    if args.robot is not None:
        if not os.path.isfile(args.robot):
            raise ConfigError(f"--robot {args.robot}: no such file")
        fields["plant"] = os.path.abspath(args.robot)
    else:
        model = resolve_model(args.plant_model) if args.plant_model in MODELS + ("default",) else None
        if model is None:
            raise ConfigError(f"--plant-model must be one of {', '.join(MODELS)} or default, got {args.plant_model!r}")
        fields["plant"] = PLANT_OF_MODEL[model]
    for flag, field in (("variants", "variants"), ("samples", "samples"), ("lstm", "lstm"),
                        ("max_epochs", "max_epochs"), ("trials", "trials"), ("targets", "n_targets"),
                        ("robot_chunk", "robot_chunk"), ("run_chunk", "run_chunk"),
                        ("finetune_steps", "finetune_steps")):
        if getattr(args, flag) is not None:
            fields[field] = getattr(args, flag)
    if args.pooled is not None:
        try:
            fields["pooled"] = tuple(int(m) for m in args.pooled.split(",") if m.strip())
        except ValueError:
            raise ConfigError(f"--pooled must be comma-separated integers, got {args.pooled!r}") from None
    if args.no_gru:
        fields["gru"] = False
    fields["quick"] = bool(args.quick)
    fields["seed"] = int(args.seed)
    if "variants" in fields and "robot_chunk" not in fields:
        fields["robot_chunk"] = min(int(fields["variants"]), QUICK["robot_chunk"] if args.quick else 32)
    return InterchangeConfig(**fields)


def run(args: argparse.Namespace) -> int:
    from .._errors import JaxsoftError
    from ..studies.interchange import interchange_markdown, run_interchange, write_outputs

    check_output(args.out, folder=True)
    try:
        config = config_from_args(args)
        raw = run_interchange(config, args.out)
    except OSError as exc:
        raise CLIError(f"--out {args.out!r}: {exc.strerror or exc}") from None
    except JaxsoftError as exc:
        raise CLIError(str(exc)) from None
    result = write_outputs(raw, args.out, plot=not args.no_plot)
    print(json.dumps(result) if args.json else interchange_markdown(raw, result["summary"]))
    return 0
