"""``jaxsoft elastica-study [--quick] [--out DIR] [--json]``: the paper's simulation study on PyElastica
Cosserat rods (hybrid, CC and the adaptive hybrid on the 25 rods), and the PRB arm's fidelity to the rod.

Needs the extra: ``pip install "jaxsoft[elastica]"``. Rods run in parallel worker processes; every finished
run is written under ``DIR/elastica_study/`` at once, and the same command again resumes after them.
"""

from __future__ import annotations

import argparse
import json
import os

from . import CLIError, check_output

HELP = "the simulation study on PyElastica rods (hybrid vs CC), and the PRB arm's fidelity to the rod"

PARTS = ("study", "fidelity")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true",
                        help="smoke version: 5 rods of 10 elements, 1 trial, 300 data periods, small LSTM; "
                             "fidelity on 3 rods (a few minutes)")
    parser.add_argument("--out", default="results",
                        help="folder for elastica_study.json, the figure and the resumable runs (default results)")
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object on stdout")
    parser.add_argument("--seed", type=int, default=0, help="data, training and trial noise seed (default 0)")
    parser.add_argument("--workers", type=int, default=None,
                        help="rod worker processes (default: the CPU cores available)")
    parser.add_argument("--trials", type=int, default=None, help="trials per rod (default 3; quick 1)")
    parser.add_argument("--elements", type=int, default=None, help="rod elements (default 30; quick 10)")
    parser.add_argument("--parts", default=",".join(PARTS),
                        help=f"comma-separated subset of {','.join(PARTS)} (default both)")


def _parts(text: str) -> tuple[str, ...]:
    parts = tuple(p.strip() for p in text.split(",") if p.strip())
    bad = [p for p in parts if p not in PARTS]
    if not parts or bad:
        raise CLIError(f"--parts must list {' and/or '.join(PARTS)}, got {text!r}")
    return parts


def _positive(name: str, value):
    if value is not None and value < 1:
        raise CLIError(f"{name} must be >= 1, got {value}")
    return value


def run(args: argparse.Namespace) -> int:
    from .._errors import JaxsoftError
    from ..studies._elastica_study import ElasticaStudyConfig, elastica_available, run_elastica_study
    from ..studies._prb_fidelity import FidelityConfig, prb_fidelity

    parts = _parts(args.parts)
    _positive("--workers", args.workers)
    _positive("--trials", args.trials)
    if args.elements is not None and args.elements < 4:
        raise CLIError(f"--elements must be >= 4, got {args.elements}")
    if not elastica_available():
        raise CLIError('PyElastica is not installed: pip install "jaxsoft[elastica]" (pyelastica==1.0.0)')
    check_output(args.out, folder=True)
    study_over = {"workers": args.workers}
    fid_over = {"workers": args.workers}
    if args.trials is not None:
        study_over["n_trials"] = args.trials
    if args.elements is not None:
        study_over["n_elements"] = fid_over["n_elements"] = args.elements
    result: dict = {}
    path = os.path.join(args.out, "elastica_study.json")

    def write():
        from .._io import atomic_write_text

        atomic_write_text(path, json.dumps(result, indent=1))

    try:
        os.makedirs(args.out, exist_ok=True)
        if "study" in parts:
            cfg = ElasticaStudyConfig.quick(**study_over) if args.quick else ElasticaStudyConfig(**study_over)
            result["study"] = run_elastica_study(config=cfg, seed=args.seed, out_dir=args.out, progress=True)
            result["study"]["config"]["quick"] = bool(args.quick)
            write()
        if "fidelity" in parts:
            fcfg = FidelityConfig.quick(**fid_over) if args.quick else FidelityConfig(**fid_over)
            result["fidelity"] = prb_fidelity(fcfg, progress=True, cache_dir=os.path.join(args.out, "elastica_study"))
            write()
    except OSError as exc:
        raise CLIError(f"--out {args.out!r}: {exc.strerror or exc}") from None
    except JaxsoftError as exc:
        raise CLIError(str(exc)) from None
    from ..studies._elastica_report import format_elastica_report

    report = format_elastica_report(result)
    from .._io import atomic_write_text

    atomic_write_text(os.path.join(args.out, "elastica_study.md"), report)
    print(json.dumps(result) if args.json else report)
    return 0
