#!/usr/bin/env bash
# The first figures on a GPU, in one command: install the CUDA build of jax next to jaxsoft, run
# `jaxsoft bench --json`, one 100,000-variant sweep chunk and an interchange study at a size meant to fit
# 5 minutes (1024 robots, each with its own LSTM on 2000 samples; not yet run on a GPU: the size is a guess
# from the CPU's cost per robot), print one JSON line.
#
#   bash benchmarks/gpu_check.sh [OUT_DIR]          # from the repository root, on a machine with a GPU
#
# Needs: an NVIDIA driver, Python >= 3.11, network access to the package index (or wheels at hand:
# JAX_WHEELS=dir installs jax[cuda12] from there with --no-index). Writes OUT_DIR/bench.json,
# OUT_DIR/sweep/ and OUT_DIR/gpu_check.json (default OUT_DIR: results/gpu_check).
#
# Goal on paper (docs/measurements/benchmarks.md): >= 1,000,000 closed-loop robot-steps/s on one H100.
# One hybrid tick of the 4-10-128 LSTM is 9.3 MFLOP, so 1e6 robot-steps/s is 9.3 TFLOP/s of matrix
# products: about 14 % of an H100's 67 TFLOP/s FP32 (and a few % at TF32); the plant and the 2x2
# kinematics fit add under 1 %.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-results/gpu_check}"
mkdir -p "$OUT"
PY="${PYTHON:-python3}"
if [ ! -d .venv-gpu ]; then "$PY" -m venv .venv-gpu; fi
. .venv-gpu/bin/activate
python -m pip install -q --upgrade pip
if [ -n "${JAX_WHEELS:-}" ]; then
  python -m pip install -q --no-index --find-links "$JAX_WHEELS" "jax[cuda12]"
else
  python -m pip install -q "jax[cuda12]"
fi
python -m pip install -q -e .
python - <<'PY'
import jax, sys
kinds = {d.platform for d in jax.devices()}
if "gpu" not in kinds:
    sys.exit(f"gpu_check: no GPU visible to jax (devices: {jax.devices()}); is the CUDA build installed?")
print(f"gpu_check: {jax.devices()[0].device_kind}, jax {jax.__version__}", file=sys.stderr)
PY
jaxsoft bench --json --batches 1,1024,16384,100000 --out "$OUT/bench.json" > /dev/null
start=$(date +%s.%N)
jaxsoft sweep --out "$OUT/sweep" --variants 100000 --weights 0.1 --trials 1 --trajectories A \
  --targets 400 --random-init 4-10-128 --chunk-variants 100000 --max-chunks 1 --no-plot --no-combined \
  --no-progress > "$OUT/sweep.json"
end=$(date +%s.%N)
ic_start=$(date +%s.%N)
jaxsoft interchange --variants 1024 --robot-chunk 1024 --samples 2000 --max-epochs 20 --no-gru --trials 1 \
  --pooled 1,16 --run-chunk 8192 --out "$OUT/interchange" --json > "$OUT/interchange.json"
ic_end=$(date +%s.%N)
python - "$OUT" "$start" "$end" "$ic_start" "$ic_end" <<'PY'
import json, os, sys
out, start, end, ic_start, ic_end = sys.argv[1], *map(float, sys.argv[2:6])
bench = json.load(open(os.path.join(out, "bench.json")))
sweep = json.load(open(os.path.join(out, "sweep.json")))
steps = 100000 * 400
line = {
    "device_kind": bench.get("device_kind"),
    "robot_steps_per_s": bench.get("robot_steps_per_s"),
    "lstm_fraction_of_matmul_peak": bench.get("lstm_fraction_of_matmul_peak"),
    "matmul_peak_gflops": bench.get("matmul_peak_gflops"),
    "speedup_vs_python_loop": bench.get("speedup_vs_python_loop"),
    "sweep_100k_variants": {"wall_s_with_compile": round(end - start, 1), "run_s": sweep.get("run_s"),
                            "robot_steps_per_s": round(steps / sweep["run_s"], 1) if sweep.get("run_s") else None},
    "goal_robot_steps_per_s": 1_000_000,
}
ic = json.load(open(os.path.join(out, "interchange.json")))
line["interchange_1024_robots"] = {"wall_s": round(ic_end - ic_start, 1), "time": ic.get("time"),
                                   "best_shared": ic["summary"]["best_shared"]}
open(os.path.join(out, "gpu_check.json"), "w").write(json.dumps(line) + "\n")
print(json.dumps(line))
PY
