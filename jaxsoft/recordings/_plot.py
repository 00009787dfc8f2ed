"""The FIR shares of one or more fingerprints as a bar chart (matplotlib, non-interactive Agg backend)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .._io import atomic_write

__all__ = ["plot_fir_shares"]


def plot_fir_shares(fingerprints: dict | Sequence[dict], path: str | os.PathLike,
                    labels: Sequence[str] | None = None, title: str | None = None) -> Path:
    """Write a PNG of the FIR shares per lag (the last bar: every lag ``>= K``).

    Args:
        fingerprints: one :func:`fingerprint` (or :func:`fir_shares`) result, or several with the same ``K``
            (grouped bars).
        path: the PNG to write (atomically; folders are created).
        labels: one legend label per fingerprint.
        title: the figure's title (default: the lag-0, 0-3 and last-bin shares of the first).

    Returns:
        ``Path(path)``.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fps = [fingerprints] if isinstance(fingerprints, dict) else list(fingerprints)
    firs = [fp.get("fir", fp) for fp in fps]
    K = firs[0]["lags"]
    if any(f["lags"] != K for f in firs):
        raise ValueError("plot_fir_shares: the fingerprints have different numbers of lags")
    labels = list(labels) if labels is not None else [f"#{i}" for i in range(len(firs))]
    x = np.arange(K + 1)
    width = 0.8 / len(firs)
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for i, (fir, label) in enumerate(zip(firs, labels)):
        ax.bar(x + (i - (len(firs) - 1) / 2) * width, fir["shares"], width, label=label)
    ax.set_xticks(x, [str(k) for k in range(K)] + [f">={K}"])
    ax.set_xlabel("lag (control periods)")
    ax.set_ylabel("share of |gain|")
    ax.set_ylim(0, 1)
    first = firs[0]
    ax.set_title(title or (f"FIR shares: lag 0 {first['share_lag0']:.2f}, lags 0-3 {first['share_lags_0_3']:.2f}, "
                           f">= {K} {first['share_beyond']:.2f}"), fontsize=10)
    if len(firs) > 1 or labels[0] != "#0":
        ax.legend(fontsize=8, ncol=max(1, len(firs) // 6))
    fig.tight_layout()
    out = atomic_write(path, lambda f: fig.savefig(f, dpi=110, format="png"))
    plt.close(fig)
    return out
