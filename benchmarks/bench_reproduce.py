"""Wall time of the README's first command, ``jaxsoft reproduce``, as a newcomer runs it on a fresh clone.

Runs the command in a child process with an empty output folder and an empty persistent compilation cache
(a fresh machine has neither), and prints JSON: the command's wall and CPU time (the child's user + system),
the per-stage wall and CPU times from its ``results.json``, the load average before and after (a figure taken
while other work shares the cores is not a result: rerun above 1.5), and the machine. The baseline of the
figure is the 15-minute budget of the README's quick start.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_reproduce.py [--quick] [--out FILE] [-- extra reproduce flags]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BUDGET_S = 15 * 60


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="time `jaxsoft reproduce --quick` instead")
    parser.add_argument("--out", default=None, help="also write the JSON here")
    parser.add_argument("--keep", default=None, metavar="DIR",
                        help="copy the command's output folder here (its report and stage records)")
    parser.add_argument("extra", nargs="*", help="further flags for jaxsoft reproduce (after --)")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory(prefix="jaxsoft-bench-reproduce-") as tmp:
        out = Path(tmp) / "results"
        env = dict(os.environ, JAXSOFT_XLA_CACHE=str(Path(tmp) / "xla"))
        env.pop("JAX_COMPILATION_CACHE_DIR", None)
        cmd = [sys.executable, "-m", "jaxsoft", "reproduce", "--out", str(out), *(["--quick"] if args.quick else []),
               *args.extra]
        load_before = os.getloadavg()
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        load_after = os.getloadavg()
        if proc.returncode != 0:
            print(proc.stderr[-4000:], file=sys.stderr)
            print(json.dumps({"error": f"jaxsoft reproduce exited {proc.returncode}"}))
            return 1
        results = json.loads((out / "results.json").read_text())
        if args.keep:
            import shutil

            shutil.copytree(out, args.keep, dirs_exist_ok=True, ignore=shutil.ignore_patterns("*.msgpack", "*.npz"))
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                                cwd=Path(__file__).resolve().parent).stdout.strip() or None
    except OSError:
        commit = None
    record = {
        "commit": commit,
        "command": "jaxsoft reproduce" + (" --quick" if args.quick else "") + "".join(f" {a}" for a in args.extra),
        "wall_s": round(wall, 1),
        "cpu_s": round((after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), 1),
        "budget_s": BUDGET_S,
        "within_budget": wall <= BUDGET_S,
        "stage_times_s": results.get("stage_times_s"),
        "load_average_before": [round(x, 2) for x in load_before],
        "load_average_after": [round(x, 2) for x in load_after],
        "machine": {"cpu_count": os.cpu_count(), "machine": platform.machine(), "processor": platform.processor(),
                    "python": platform.python_version()},
    }
    text = json.dumps(record, indent=1)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
