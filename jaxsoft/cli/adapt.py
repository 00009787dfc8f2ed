"""``jaxsoft adapt``: the adaptive hybrid weight, gradients w.r.t. ``w``, the LSTM fine-tuned through the
population (see docs/concepts/adaptive.md). Prints one JSON object; ``--out DIR`` also writes
``adapt.json`` and the ``w_t`` figure there.

Examples::

    jaxsoft adapt --quick --json
    jaxsoft adapt --checkpoint results/cache/lstm.msgpack --variants 256 --trials 3 --out results/adapt
    jaxsoft adapt --plant memory_plant ...   # any registered four-chamber-like plant
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from . import CLIError, check_output, plant_argument

HELP = "adaptive hybrid weight, gradients w.r.t. w, LSTM fine-tuned through the plant population"
DEFAULT_CHECKPOINT = os.path.join("results", "cache", "lstm.msgpack")
PARTS = ("eval", "gradient", "finetune")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..plants._registry import plant_names

    parser.add_argument("--quick", action="store_true",
                        help="small sizes (2 named robots, 4 variants, 60 targets, 1 trial, w grid 0:1:5)")
    parser.add_argument("--plant", type=plant_argument, default="four_chamber", metavar="NAME|ROBOT.json",
                        help=f"registered plant ({', '.join(plant_names())}; default four_chamber) or a robot file "
                             "(jaxsoft identify's twin.json): its own plant and working space, the robot and "
                             "--variants around it")
    src = parser.add_mutually_exclusive_group()
    src.add_argument("--checkpoint", default=None, help=f"LSTM checkpoint (default {DEFAULT_CHECKPOINT})")
    src.add_argument("--random-init", default=None, metavar="L-W-H", help="untrained LSTM (tests only)")
    parser.add_argument("--variants", type=int, default=None, help="beta-like variants (default 256; quick 4)")
    parser.add_argument("--variant-seed", type=int, default=0)
    parser.add_argument("--robots", default=None, help="named robots, comma-separated (default all seven)")
    parser.add_argument("--trials", type=int, default=None, help="trials per robot and trajectory (default 3)")
    parser.add_argument("--targets", type=int, default=None, help="targets per trajectory (default 400)")
    parser.add_argument("--w", "--weights", dest="weights", default=None,
                        help="the fixed-w grid: START:STOP:COUNT or a list, including 0 (default 0:1:21; "
                             "--weights is the former spelling)")
    parser.add_argument("--solver", choices=("iterative", "ridge"), default="iterative")
    parser.add_argument("--parts", default=",".join(PARTS), help=f"comma-separated subset of {','.join(PARTS)}")
    parser.add_argument("--grad-steps", type=int, default=None)
    parser.add_argument("--grad-variants", type=int, default=None, help="variants of the population descent")
    parser.add_argument("--finetune-steps", type=int, default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tune", action="store_true",
                        help="instead: the alpha0-only grid the frozen hyper-parameters were chosen from")
    parser.add_argument("--json", action="store_true", help="print exactly one JSON object on stdout")
    parser.add_argument("--out", default=None, help="folder for adapt.json and adapt_w.png")
    parser.add_argument("--no-progress", action="store_true")


def _int(name, value, low=1):
    if value is not None and value < low:
        raise CLIError(f"--{name} must be an integer >= {low}, got {value}")
    return value


def config_from_args(args: argparse.Namespace):
    """The :class:`~jaxsoft.studies.adapt.AdaptConfig` of the flags (``CLIError`` for bad values)."""
    from ..plants._robot_file import is_robot_file
    from ..studies.adapt import AdaptConfig
    from ..studies.sweep import parse_weights

    fields: dict = {"plant": args.plant, "variant_seed": args.variant_seed, "seed": args.seed, "solver": args.solver}
    if args.quick:
        fields.update(robots=("alpha0", "beta3"), variants=4, n_targets=60, trials=1,
                      weights=(0.0, 0.1, 0.25, 0.5, 0.75, 1.0), grad_steps=2, grad_variants=2,
                      finetune_steps=3, finetune_batch=2, finetune_ticks=10, finetune_eval_variants=4)
    for flag, field in (("variants", "variants"), ("trials", "trials"), ("targets", "n_targets"),
                        ("grad_steps", "grad_steps"), ("finetune_steps", "finetune_steps")):
        v = _int(flag.replace("_", "-"), getattr(args, flag))
        if v is not None:
            fields[field] = v
    if _int("grad-variants", args.grad_variants, 0) is not None:
        fields["grad_variants"] = args.grad_variants
    if args.robots is not None:
        fields["robots"] = tuple(r.strip() for r in args.robots.split(",") if r.strip())
    elif is_robot_file(args.plant):
        fields["robots"] = ()  # a robot file's plant: the robot itself, then --variants around it
    if args.weights is not None:
        ws = tuple(float(w) for w in parse_weights(args.weights))
        if 0.0 not in ws:
            raise CLIError(f"--w must include 0 (the LSTM alone), got {args.weights}")
        fields["weights"] = ws
    return AdaptConfig(**fields)


def _load_lstm(args, entry):
    from ..controllers._lstm import LSTMConfig, init_lstm_params
    from ..learn._checkpoint import load_checkpoint

    if args.random_init is not None:
        import jax

        cfg = LSTMConfig.from_label(args.random_init, obs_dim=entry.obs_dim, act_dim=entry.act_dim)
        return cfg, init_lstm_params(cfg, jax.random.PRNGKey(args.seed))
    path = args.checkpoint or DEFAULT_CHECKPOINT
    if args.checkpoint is None and not os.path.isfile(path):
        raise CLIError(f"no LSTM: give --checkpoint FILE (jaxsoft reproduce writes {DEFAULT_CHECKPOINT})")
    cfg, params, _ = load_checkpoint(path)
    return cfg, params


def _progress_factory(enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    def make(label):
        bar = tqdm(desc=label, file=sys.stderr, unit="it", leave=False)

        def update(*a):
            if len(a) == 2:  # closed_loop_batch: (done, total)
                bar.total = a[1]
                bar.n = a[0]
                bar.refresh()
            else:
                bar.update(a[0] if a else 1)

        return update

    return make


def _writer(out_dir):
    """Write the result so far to ``out_dir/adapt.json`` after each part (``None``: nothing)."""
    if not out_dir:
        return None
    from .._io import atomic_write_text

    os.makedirs(out_dir, exist_ok=True)
    return lambda result: atomic_write_text(os.path.join(out_dir, "adapt.json"), json.dumps(result, indent=1))


def run(args: argparse.Namespace) -> int:
    from .._errors import JaxsoftError
    from ..plants._registry import plant_entry
    from ..studies.adapt import run_adapt_study

    if args.out:
        check_output(args.out, folder=True)  # before any work: one line, exit 2
    parts = tuple(p.strip() for p in args.parts.split(",") if p.strip())
    bad = [p for p in parts if p not in PARTS]
    if bad:
        raise CLIError(f"--parts: unknown parts {bad}; allowed: {', '.join(PARTS)}")
    try:
        config = config_from_args(args)
        lstm_cfg, lstm_params = _load_lstm(args, plant_entry(args.plant))
        if args.tune:
            from ..studies.adapt import tune_hyper

            print(json.dumps(tune_hyper(config, lstm_cfg, lstm_params), indent=None if args.json else 1))
            return 0
        result = run_adapt_study(config, lstm_cfg, lstm_params, parts=parts,
                                 progress=_progress_factory(not args.no_progress), on_part=_writer(args.out))
    except (JaxsoftError, ValueError) as exc:
        raise CLIError(str(exc)) from None
    if args.out:
        from ..studies.adapt import plot_w_trace

        _writer(args.out)(result)
        plot_w_trace(result, os.path.join(args.out, "adapt_w.png"))
    if not args.json:
        trace = result.pop("w_trace", None)
        print(json.dumps(result, indent=1))
        if trace is not None:
            result["w_trace"] = trace
    else:
        print(json.dumps(result))
    return 0
