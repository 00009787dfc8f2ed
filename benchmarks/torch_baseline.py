"""Paper-style eager PyTorch baseline alone (JSON): one robot at a time, one LSTM forward per tick, K fitted
by 5 Adam steps and the action by 5 more per tick (``jaxsoft.bench._torch.TorchEagerHybrid``), closing the loop
on the jitted per-robot plant step. Needs the ``bench`` extra (``pip install -e '.[bench]'``, torch 2.13.0
CPU build).

The authors' sister code also reloads the LSTM checkpoint at every control step; that cost is left out
here, which only makes the baseline faster.

    .venv/bin/python benchmarks/torch_baseline.py [--robots 2] [--ticks 50] [--lstm 4-10-128] [--threads N]
"""

from __future__ import annotations

import argparse

from jaxsoft.bench._throughput import emit_json


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=2)
    parser.add_argument("--ticks", type=int, default=50)
    parser.add_argument("--lstm", default="4-10-128")
    parser.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default torch's)")
    parser.add_argument("--out", default=None)
    args = parser.parse_args(argv)

    from jaxsoft.bench._throughput import (
        closed_loop_setup,
        environment,
        peak_rss_mb,
    )
    from jaxsoft.bench._torch import torch_available, torch_eager_throughput

    ok, reason = torch_available()
    if ok and args.threads:
        import torch

        torch.set_num_threads(args.threads)
    setup = closed_loop_setup(args.lstm)
    result = {"benchmark": "torch_eager_hybrid", "lstm": args.lstm,
              **(torch_eager_throughput(setup, args.robots, args.ticks) if ok else {"available": False,
                                                                                     "reason": reason}),
              "peak_rss_mb": round(peak_rss_mb(), 1), **environment()}
    return emit_json(result, args.out)


if __name__ == "__main__":
    main()
