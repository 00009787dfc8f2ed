"""Compare two ``results.json`` files figure by figure: every number both hold, outside the timings and the
configuration, must be equal to the bit (``float`` equality after JSON). Prints JSON: how many figures both
hold, how many differ (with the first differences), and the keys only one of them holds.

    python benchmarks/compare_results.py BEFORE/results.json AFTER/results.json
"""

from __future__ import annotations

import json
import sys

SKIP = ("timing_s", "stage_times_s", "config", "not_run")


def _leaves(obj, path=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            if not path and k in SKIP:
                continue
            yield from _leaves(v, path + (str(k),))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _leaves(v, path + (str(i),))
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        yield "/".join(path), obj


def main(argv=None) -> int:
    a_path, b_path = (argv or sys.argv[1:])[:2]
    a = dict(_leaves(json.load(open(a_path))))
    b = dict(_leaves(json.load(open(b_path))))
    both = sorted(set(a) & set(b))
    diff = [(k, a[k], b[k]) for k in both if a[k] != b[k]]
    print(json.dumps({"figures_in_both": len(both), "differ": len(diff), "first_differences": diff[:20],
                      "only_before": sorted(set(a) - set(b))[:20], "only_after": sorted(set(b) - set(a))[:20]},
                     indent=1))
    return 1 if diff else 0


if __name__ == "__main__":
    raise SystemExit(main())
