"""``jaxsoft sweep``: vmapped sweeps over w and robot variants, written chunk by chunk (see
docs/how-to/sweep.md).

Examples::

    jaxsoft sweep --out runs/w --checkpoint results/lstm.msgpack --w 0:1:21 --variants 1000
    jaxsoft sweep --out runs/arms --plant arm --checkpoint arm_lstm.msgpack --E-pa 5e3:15e3:5 --nu 0.25:0.75:5

Running the same command again resumes after the finished chunks.
"""

from __future__ import annotations

import argparse
import json
import os

from . import CLIError, check_output, plant_argument

#: The four-chamber LSTM checkpoint ``jaxsoft reproduce`` writes (default ``--out results``).
DEFAULT_CHECKPOINT = os.path.join("results", "cache", "lstm.msgpack")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, help="results folder (created; an existing one is resumed)")
    from ..plants._registry import plant_names

    parser.add_argument("--plant", type=plant_argument, default="four_chamber", metavar="NAME|ROBOT.json",
                        help=f"registered plant ({', '.join(plant_names())}; default four_chamber) or a robot file "
                             "(jaxsoft identify's twin.json): its own plant and working space, the robot and "
                             "--variants around it")
    parser.add_argument("--robot", type=plant_argument, default=None, metavar="ROBOT.json",
                        help="a robot file (jaxsoft identify's twin.json): the sweep on that robot and --variants "
                             "robots of its mold (the same as --plant ROBOT.json)")
    from ..studies.sweep._config import sweep_controllers

    parser.add_argument("--controller", choices=sweep_controllers(), default="hybrid",
                        help="hybrid (LSTM + K, swept over --w), hybrid-jacobian / hybrid-arx (the Jacobian "
                             "or ARX model in place of K), lstm (w = 0; a GRU checkpoint gives the GRU), an "
                             "online controller alone (w = 1): kinematics, jacobian, arx; or cc, the four-chamber "
                             "CC baseline identified on alpha0's run collected in the sweep's plant with --seed "
                             "(--cc-samples, --cc-steps; no network)")
    parser.add_argument("--w", "--weights", dest="weights", default=None,
                        help="values of w: START:STOP:COUNT (0:1:21), a list (0,0.1,0.5) or one value "
                             "(default 0.1 for the hybrid; --weights is the former spelling)")
    parser.add_argument("--solver", choices=("iterative", "ridge"), default="iterative",
                        help="kinematics fit: paper-faithful Adam steps or the exact ridge solve")
    parser.add_argument("--robots", default="", help="named robots, comma-separated (alpha0,...,beta3); a path "
                        "ending in .json is a robot file (jaxsoft identify's twin.json)")
    parser.add_argument("--variants", type=int, default=None,
                        help="beta-like variants from --variant-seed (four-chamber), or arms drawn from the "
                             "--E-pa x --nu box with --arm-sampling uniform")
    parser.add_argument("--variant-seed", type=int, default=0)
    parser.add_argument("--spread", type=float, default=None, help="relative manufacturing spread of variants")
    parser.add_argument("--E-pa", dest="e_pa", default=None,
                        help="arm Young's modulus (Pa): grid values (5e3:15e3:5) or LOW,HIGH for uniform sampling")
    parser.add_argument("--nu", default=None, help="arm Poisson ratio: grid values (0.25:0.75:5) or LOW,HIGH")
    parser.add_argument("--arm-sampling", choices=("grid", "uniform"), default="grid")
    parser.add_argument("--memory-scales", default=None, metavar="VALUES",
                        help="memory strengths (0 = no creep or hysteresis, 1 = the robots, 2 = twice): every "
                             "robot once per value, e.g. 0:2:5; four_chamber plant only")
    parser.add_argument("--trajectories", default=None, help="comma-separated (default A,B; the arm: arm)")
    parser.add_argument("--targets", type=int, default=400, help="targets per trajectory (control ticks)")
    parser.add_argument("--trials", type=int, default=3, help="runs per variant x w x trajectory")
    parser.add_argument("--period", type=float, default=None, help="control period in s (default 0.3; arm 1.0)")
    parser.add_argument("--seed", type=int, default=0, help="plant-noise seed")
    src = parser.add_mutually_exclusive_group()
    src.add_argument("--checkpoint", default=None,
                     help=f"LSTM checkpoint (jaxsoft train / reproduce; default {DEFAULT_CHECKPOINT} if it exists)")
    src.add_argument("--random-init", default=None, metavar="L-W-H",
                     help="untrained LSTM of this shape (throughput and tests only)")
    parser.add_argument("--init-seed", type=int, default=0, help="seed of --random-init")
    parser.add_argument("--cc-samples", type=int, default=2000,
                        help="--controller cc: samples of alpha0's identification run (default 2000)")
    parser.add_argument("--cc-steps", type=int, default=1500,
                        help="--controller cc: Adam steps of the CC identification (default 1500)")
    parser.add_argument("--chunk-variants", type=int, default=256, help="variants per chunk on disk")
    parser.add_argument("--batch-variants", type=int, default=None,
                        help="variants per compiled call (memory knob; default about 2048 runs per call)")
    parser.add_argument("--max-chunks", type=int, default=None, help="stop after computing this many chunks")
    parser.add_argument("--distributed", action="store_true",
                        help="initialise jax.distributed (several hosts; see docs/concepts/sweeps.md)")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--no-plot", action="store_true")
    parser.add_argument("--no-combined", action="store_true", help="do not write results.csv")


def config_from_args(args: argparse.Namespace):
    """The :class:`~jaxsoft.studies.sweep.SweepConfig` the flags describe. Raises ``JaxsoftError`` subclasses."""
    from .._errors import ConfigError, JaxsoftError
    from ..plants._registry import plant_entry
    from ..studies.sweep import SweepConfig, file_sha256, parse_values, parse_weights

    if args.robot is not None:
        from ..plants._robot_file import is_robot_file

        if not is_robot_file(args.robot):
            raise ConfigError(f"--robot takes a robot file (a path ending in .json), got {args.robot!r}; a registered "
                              "plant is --plant NAME")
        if args.plant != "four_chamber":
            raise ConfigError(f"--robot {args.robot} and --plant {args.plant}: give one of them")
        args.plant = args.robot
    entry = plant_entry(args.plant)
    arm = args.plant == "arm"  # --E-pa / --nu are the arm's flags
    from ..controllers._registry import controller_entry

    ctrl_entry = controller_entry(args.controller)
    fixed_w = None if "w" in ctrl_entry.vmapped else (1.0,) if ctrl_entry.online_only else (0.0,)
    if args.weights is None:
        weights = fixed_w or (0.1,)
    else:
        weights = parse_weights(args.weights)
        if fixed_w is not None and weights != fixed_w:
            raise ConfigError(f"--w applies to --controller hybrid, hybrid-jacobian and hybrid-arx only "
                              f"({args.controller} is w = {fixed_w[0]:g})")
    if args.variants is not None and args.variants < 1:
        raise ConfigError(f"--variants must be an integer >= 1, got {args.variants} (zero variants is not a sweep)")
    robots = tuple(r.strip() for r in args.robots.split(",") if r.strip())
    if robots:
        from ..plants._robots import ROBOT_NAMES

        from ..plants._robot_file import is_robot_file, load_robot

        unknown = [r for r in robots if r not in ROBOT_NAMES and not is_robot_file(r)]
        if unknown:
            raise ConfigError(f"--robots: unknown robots {unknown}; known robots: {', '.join(ROBOT_NAMES)}, "
                              "or a robot file (a path ending in .json, e.g. jaxsoft identify's twin.json)")
        for r in robots:
            if is_robot_file(r):
                try:
                    load_robot(r)
                except JaxsoftError as exc:
                    raise ConfigError(f"--robots: {exc}") from None
        robots = tuple(os.path.abspath(r) if is_robot_file(r) else r for r in robots)
    e_pa = nu = ()
    if arm:
        if args.e_pa is None or args.nu is None:
            raise ConfigError("--plant arm needs --E-pa and --nu (e.g. --E-pa 5e3:15e3:5 --nu 0.25:0.75:5)")
        e_pa = parse_values(args.e_pa, "--E-pa", low=0.0, strict_low=True)
        nu = parse_values(args.nu, "--nu", low=-1.0, high=1.0, strict_low=True)
    elif args.e_pa is not None or args.nu is not None:
        raise ConfigError("--E-pa and --nu apply to --plant arm only")
    if args.trajectories is None:
        trajectories = tuple(entry.trajectories)
    else:
        trajectories = tuple(t.strip() for t in args.trajectories.split(",") if t.strip())
    checkpoint = args.checkpoint
    cc = args.controller == "cc"
    if cc and (checkpoint is not None or args.random_init is not None):
        raise ConfigError("--checkpoint and --random-init do not apply to --controller cc (the CC uses no network)")
    if not cc and (args.cc_samples != 2000 or args.cc_steps != 1500):
        raise ConfigError("--cc-samples and --cc-steps apply to --controller cc only")
    if checkpoint is None and args.random_init is None and not (arm or cc) and os.path.isfile(DEFAULT_CHECKPOINT):
        checkpoint = DEFAULT_CHECKPOINT  # the LSTM that `jaxsoft reproduce` trained
    if cc:
        lstm = SweepConfig.__dataclass_fields__["lstm"].default_factory()  # unused, and left out of the hash
    elif checkpoint is not None:
        try:
            lstm = {"checkpoint": os.path.abspath(checkpoint), "sha256": file_sha256(checkpoint)}
        except OSError as exc:
            raise ConfigError(f"--checkpoint {checkpoint}: cannot read ({exc.strerror or exc})") from None
    elif args.random_init is not None:
        lstm = {"random_init": args.random_init, "seed": args.init_seed}
    else:
        raise ConfigError("give the LSTM weights: --checkpoint FILE (from jaxsoft train or reproduce; "
                          f"{DEFAULT_CHECKPOINT} is used when it exists), or --random-init L-W-H for an "
                          "untrained network (throughput only)")
    return SweepConfig(
        plant=args.plant,
        period_s=args.period if args.period is not None else entry.default_period_s,
        controller=args.controller,
        weights=weights,
        solver=args.solver,
        robots=robots,
        variants=args.variants or 0,
        variant_seed=args.variant_seed,
        spread=args.spread,
        arm_e_pa=e_pa,
        arm_nu=nu,
        arm_sampling=args.arm_sampling,
        trajectories=trajectories,
        n_targets=args.targets,
        trials=args.trials,
        seed=args.seed,
        lstm=lstm,
        chunk_variants=args.chunk_variants,
        memory_scales=() if args.memory_scales is None else parse_values(args.memory_scales, "--memory-scales",
                                                                           low=0.0),
        cc_samples=args.cc_samples,
        cc_steps=args.cc_steps,
    )


def run(args: argparse.Namespace) -> int:
    from .._errors import JaxsoftError
    from ..studies.sweep import run_sweep

    try:
        if args.distributed:
            from ..loop._sharding import initialize_distributed

            initialize_distributed()
        config = config_from_args(args)
        check_output(args.out, folder=True)
        if args.batch_variants is not None and args.batch_variants < 1:
            raise CLIError(f"--batch-variants must be >= 1, got {args.batch_variants}")
        result = run_sweep(
            config,
            args.out,
            batch_variants=args.batch_variants,
            progress=not args.no_progress,
            combined=not args.no_combined,
            plot=not args.no_plot,
            max_chunks=args.max_chunks,
        )
    except JaxsoftError as exc:
        raise CLIError(str(exc)) from None
    import jax

    from .._resources import peak_rss_mb

    report = {
        "out": str(result.out_dir),
        "config_hash": config.config_hash,
        "variants": result.n_variants,
        "chunks": result.n_chunks,
        "chunks_computed": len(result.computed),
        "chunks_resumed": len(result.resumed),
        "finished": result.summary is not None,
        "run_s": round(result.run_s, 2),
        "peak_rss_mb": round(peak_rss_mb(), 1),
        "devices": jax.device_count(),
    }
    if result.summary is not None:
        report["best_w_by_population"] = {
            g: s["best_w_of_population"] for g, s in result.summary["populations"].items()
        }
    if jax.process_index() == 0:
        print(json.dumps(report))
    return 0
