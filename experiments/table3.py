"""Table 3: hybrid at 4 Hz / 2.5 Hz (0.25 s / 0.4 s) and with 300 / 500 targets.

Thin entry point over the library: runs the stages this study needs (`jaxsoft._reproduce.STUDY_STAGES`),
loading any already cached in the output folder, then writes OUT/report.md and OUT/results.json.

    python experiments/table3.py [--quick] [--out results]
"""

import argparse

from jaxsoft._reproduce import STUDY_STAGES, ReproduceConfig, reproduce

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="reduced smoke version")
    parser.add_argument("--out", default="results", help="output folder (default results/)")
    args = parser.parse_args()
    config = ReproduceConfig.quick_config() if args.quick else ReproduceConfig.full()
    results = reproduce(args.out, config, stages=STUDY_STAGES["table3"])
    print(results.get("table3"))
