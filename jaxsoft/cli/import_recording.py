"""``jaxsoft import``: a rig's recording (CSV with a header, or ``.npz`` of named arrays) into jaxsoft
datasets, every choice in the metadata; tracker dropouts reported and cut into valid segments."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from . import CLIError, check_output

HELP = "import a rig's recording (CSV or .npz) into jaxsoft datasets"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recordings", nargs="+", metavar="RECORDING",
                        help="a .csv file with a header, or an .npz file of named arrays")
    parser.add_argument("--out", required=True,
                        help="output .npz (one recording) or folder (several: FOLDER/STEM.npz each); a recording "
                             "cut into several segments gives STEM.segNN.npz, one dataset per segment")
    parser.add_argument("--map", default=None, metavar="FILE.toml",
                        help="the columns and choices from a TOML file (keys as the flags; flags win)")
    parser.add_argument("--positions", default=None, metavar="COLS",
                        help="position columns/arrays, comma-separated (3 are projected onto their plane)")
    parser.add_argument("--actions", default=None, metavar="COLS",
                        help="action columns/arrays, comma-separated, one per actuator")
    time = parser.add_mutually_exclusive_group()
    time.add_argument("--time", default=None, metavar="COL",
                      help="time column/array (default: 'time' if there is one)")
    time.add_argument("--no-time", action="store_true", help="no time column: each row is one control period")
    parser.add_argument("--position-unit", choices=("m", "cm", "mm"), default=None, help="the tracker's unit")
    parser.add_argument("--time-unit", choices=("s", "ms", "us", "ns"), default=None, help="time unit (default s)")
    parser.add_argument("--action-range", default=None, metavar="RANGE",
                        help="device range mapped onto [-1, 1]: 'data' (each actuator's own, default), LO:HI "
                             "for all, or LO:HI,LO:HI,... one per actuator")
    parser.add_argument("--period", type=float, default=None, metavar="S",
                        help="control period of the dataset in s (default: the rate the commands change at)")
    align = parser.add_mutually_exclusive_group()
    align.add_argument("--positions-after-actions", dest="alignment", action="store_const", const="after",
                       help="a row's position was measured after its command was applied")
    align.add_argument("--positions-before-actions", dest="alignment", action="store_const", const="before",
                       help="a row's position was measured before its command was applied")
    parser.add_argument("--action-rule", choices=("mean", "start"), default=None,
                        help="a resampled period's action: the command's time-weighted mean over the period "
                             "(default) or the command in force at its start")
    parser.add_argument("--robot", default=None, help="robot name recorded in the dataset (default: the file stem)")
    parser.add_argument("--frozen-s", type=float, default=None, metavar="S",
                        help="a marker repeating one position this long (default 0.1 s) ...")
    parser.add_argument("--frozen-jump-mm", type=float, default=None, metavar="MM",
                        help="... then jumping more than this (default 0.5 mm) was lost by the tracker")
    parser.add_argument("--min-segment", type=int, default=None, metavar="N",
                        help="drop valid stretches shorter than N periods (default 10)")
    parser.add_argument("--delimiter", default=None, help="CSV field separator (default ',')")
    parser.add_argument("--json", action="store_true", help="print the import reports as one JSON object")


def spec_from_args(args):
    """The :class:`ImportSpec` the flags and the mapping file give (flags win)."""
    from .._errors import ConfigError
    from ..recordings._spec import ImportSpec, load_mapping, parse_action_range

    fields = load_mapping(args.map) if args.map else {}
    flags = {
        "positions": tuple(c.strip() for c in args.positions.split(",")) if args.positions else None,
        "actions": tuple(c.strip() for c in args.actions.split(",")) if args.actions else None,
        "time": None if args.no_time else args.time,
        "position_unit": args.position_unit, "time_unit": args.time_unit,
        "action_range": parse_action_range(args.action_range) if args.action_range else None,
        "period_s": args.period, "alignment": args.alignment, "action_rule": args.action_rule,
        "robot": args.robot, "frozen_s": args.frozen_s, "frozen_jump_mm": args.frozen_jump_mm,
        "min_segment_periods": args.min_segment, "delimiter": args.delimiter,
    }
    for key, value in flags.items():
        if value is not None or (key == "time" and args.no_time) or (key == "action_range" and args.action_range):
            fields[key] = value
    needed = {"positions": "--positions", "actions": "--actions", "position_unit": "--position-unit",
              "alignment": "--positions-after-actions or --positions-before-actions"}
    missing = [flag for key, flag in needed.items() if fields.get(key) is None]
    if missing:
        raise ConfigError(f"give {missing[0]} (or its key in --map)"
                          + (f"; also missing: {', '.join(missing[1:])}" if len(missing) > 1 else ""))
    return ImportSpec(**fields)


def _alignment_text(a: dict) -> str:
    """The alignment check in words."""
    said = f"declared '{a['declared']}'"
    if a["verdict"] == "inconclusive":
        return f"{said}; the data's response cannot tell" + (f" ({a['reason']})" if a.get("reason") else "")
    if "onset_rows" in a:  # a high-rate recording: the response around the command's changes
        if a["verdict"] == "after":
            return f"{said}; the position moves in the very row where the command changes: only 'after' fits"
        return (f"{said}; the position does not move in the row where the command changes, the marker answers "
                f"{a['onset_rows']} rows ({a['onset_s']:.3f} s) later: 'before' fits, and 'after' with that dead time")
    if a["verdict"] == "after":
        return f"{said}; a row's position responds to its own row's command: only 'after' fits"
    return f"{said}; a row's position responds to the previous row's command, not its own: 'before' fits"


def _summary(rec_path: str, result, paths) -> list[str]:
    rep = result.report
    lines = [(f"{rec_path}: {rep['n_rows']} rows, {rep['duration_s']:.1f} s -> {result.n_samples} samples at "
             f"{result.period_s:g} s in {len(result.segments)} segment(s) ({rep['resampling']['mode']})")]
    if rep["plane"]:
        lines.append(f"  plane of motion: {rep['plane']['out_of_plane_rms_mm']:.2f} mm rms off the plane")
    ranges = ", ".join(f"{c} [{lo:g}, {hi:g}]" for c, (lo, hi) in zip(rep["actions"]["columns"], rep["actions"]["range"]))
    lines.append(f"  actions ({rep['actions']['range_source']} range) -> [-1, 1]: {ranges}")
    for e in rep["dropouts"]:
        extra = ""
        if e["kind"] == "frozen":
            extra = f", {e['duration_s']:.2f} s" + ("" if e["jump_mm"] is None else f", then a {e['jump_mm']:.2f} mm jump")
        lines.append(f"  dropout ({e['kind']}): {e['where']}{extra}")
    for c in rep["cuts"]:
        lines.append(f"  cut periods {c['periods'][0]}-{c['periods'][1]} (t = {c['t_s'][0]:.1f}-{c['t_s'][1]:.1f} s): "
                     f"{c['why']}" + (f" [{'; '.join(c['causes'])}]" if c["causes"] else ""))
    lines.append("  alignment: " + _alignment_text(rep["alignment"]))
    for p, s in zip(paths, result.segments):
        lines.append(f"  wrote {p} ({s.n_samples} samples, t = {s.t_s[0]:.1f}-{s.t_s[1]:.1f} s)")
    return lines


def run(args: argparse.Namespace) -> int:
    from ..recordings._import import import_recording, write_import

    spec = spec_from_args(args)
    out = Path(args.out)
    several = len(args.recordings) > 1
    to_folder = several or out.is_dir() or args.out.endswith(("/", "\\"))
    if not to_folder and out.suffix != ".npz":
        raise CLIError(f"--out must name a .npz file (or a folder), got {args.out!r}")
    check_output(out, folder=to_folder)
    stems = [Path(r).stem for r in args.recordings]
    if len(set(stems)) < len(stems):
        raise CLIError("two recordings have the same file name; import them into different folders")
    reports, warnings = [], []
    for rec_path in args.recordings:
        result = import_recording(rec_path, spec)
        target = out / f"{Path(rec_path).stem}.npz" if to_folder else out
        paths = write_import(result, target)
        reports.append({"recording": rec_path, "written": [str(p) for p in paths], "n_samples": result.n_samples,
                        "period_s": result.period_s, **result.report})
        if not result.report["alignment"]["agrees"]:
            warnings.append(f"jaxsoft import: warning: {rec_path}: declared '{spec.alignment}' but the data's "
                            f"response supports '{result.report['alignment']['verdict']}'")
        if not args.json:
            print("\n".join(_summary(rec_path, result, paths)))
    if args.json:
        print(json.dumps(reports if several else reports[0], indent=2))
    for w in warnings:
        print(w, file=sys.stderr)
    return 0
