"""``jaxsoft fingerprint``: the memory of a dataset, real or simulated -- the FIR shares of the position's
response per lag, a memory-free cubic map's held-out residual and a linear ARX model's held-out errors."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from . import CLIError, check_output

HELP = "the memory of a dataset: FIR shares per lag, cubic-map residual, ARX prediction errors"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("data", nargs="+", metavar="DATA.npz",
                        help="a dataset; several (e.g. the segments of one imported recording) are pooled, "
                             "each regression row using history from its own file only")
    parser.add_argument("--json", action="store_true", help="print the fingerprint as one JSON object")
    parser.add_argument("--out", default=None, metavar="DIR", help="write DIR/fingerprint.json and DIR/fir_shares.png")
    parser.add_argument("--lags", type=int, default=10, help="K: lags fitted one by one; the last bin holds every "
                        "lag >= K (default 10)")
    parser.add_argument("--horizon", type=int, default=None,
                        help="oldest lag + 1 of the tail (default 8 K)")
    parser.add_argument("--tail", choices=("dyadic", "flat", "none"), default="dyadic",
                        help="how the lags >= K enter: dyadic bins (default), one flat mean, or only lag K")
    parser.add_argument("--holdout", type=float, default=0.2,
                        help="held-out fraction at the end of each dataset for the cubic map and ARX (default 0.2)")
    parser.add_argument("--arx", default="2,2", metavar="NA,NB", help="ARX orders (default 2,2)")


def _text(fp: dict, names: list[str]) -> str:
    fir, cub, arx = fp["fir"], fp["cubic"], fp["arx"]
    period = f" at {fp['period_s']:g} s" if fp["period_s"] else ""
    half = f"lag {fir['half_lag']}" + (f" ({fir['half_lag_s']:.2f} s)" if "half_lag_s" in fir else "")
    K = fir["lags"]
    lines = [
        (f"{', '.join(names)}: {fp['n_samples']} samples{period} in {fp['n_segments']} segment(s), "
        f"{fp['act_dim']} actions -> {fp['obs_dim']} positions, working space side {fp['side']:.2f}"),
        (f"FIR shares (tail {fir['tail']}): lag 0 {fir['share_lag0']:.3f}  lags 0-3 {fir['share_lags_0_3']:.3f}  "
        f">= {K} {fir['share_beyond']:.3f}  half by {half}  (fit R^2 {fir['r2']:.3f})"),
        "  per lag: " + " ".join(f"{s:.3f}" for s in fir["shares"]),
        f"cubic map residual (held out): {cub['residual_pct']:.2f} % of the working space",
        f"ARX {tuple(arx['orders'])} (held out): one-step {arx['one_step_pct']:.2f} %, free-run "
        f"{arx['free_run_pct']:.2f} %" + ("" if arx["stable"] else f" (unstable: spectral radius {arx['spectral_radius']:.3f})"),
    ]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from .._errors import DatasetError
    from ..learn._dataset import load_dataset
    from ..recordings._fingerprint import fingerprint
    from ..recordings._plot import plot_fir_shares

    try:
        orders = tuple(int(v) for v in args.arx.split(","))
        if len(orders) != 2:
            raise ValueError
    except ValueError:
        raise CLIError(f"--arx must be NA,NB (two integers), got {args.arx!r}") from None
    if args.lags < 1:
        raise CLIError(f"--lags must be >= 1, got {args.lags}")
    if not 0.0 < args.holdout < 1.0:
        raise CLIError(f"--holdout must lie in (0, 1), got {args.holdout}")
    if args.out:
        check_output(args.out, folder=True)
    datasets = [load_dataset(p) for p in args.data]
    periods = {round(d.period_s, 9) for d in datasets}
    if len(periods) > 1:
        raise DatasetError(f"the datasets have different periods {sorted(periods)} s; fingerprint one at a time")
    fp = fingerprint([(d.actions, d.positions) for d in datasets], lags=args.lags, horizon=args.horizon,
                     tail=args.tail, holdout=args.holdout, arx_orders=orders, period_s=datasets[0].period_s)
    fp["data"] = [{"path": str(p), "robot": d.robot, "source": d.metadata.get("source"), "n_samples": d.n_samples}
                  for p, d in zip(args.data, datasets)]
    if args.out:
        out = Path(args.out)
        from .._io import atomic_write_text

        atomic_write_text(out / "fingerprint.json", json.dumps(fp, indent=2) + "\n")
        plot_fir_shares(fp, out / "fir_shares.png", labels=[datasets[0].robot],
                        title=f"{datasets[0].robot}: FIR shares per lag ({fp['period_s']:g} s periods)")
    if args.json:
        print(json.dumps(fp, indent=2))
    else:
        print(_text(fp, [Path(p).name for p in args.data]))
        if args.out:
            print(f"wrote {Path(args.out) / 'fingerprint.json'} and {Path(args.out) / 'fir_shares.png'}")
    return 0
