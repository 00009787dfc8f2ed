"""The memory of a dataset, real or simulated: how much of the position's response to an action comes in
the period the action is applied, and how much later.

Inputs are one or more segments ``(actions (T, m), positions (T + 1, d))`` of one robot (a dataset, or the
valid segments of one recording), ``positions[t + 1]`` measured at the end of the period in which
``actions[t]`` was held. Each regression row uses history from its own segment only. Three figures:

* **FIR response**: least squares of the position ``positions[t + 1]`` (as a fraction of the working
  space's side, both axes) on ``actions[t - k]`` for lags ``k = 0 .. K - 1`` one by one, on the actions
  older than that, and a constant. The share of lag ``k`` is ``|G_k|_F / sum_j |G_j|_F``: the Frobenius norm
  of its gain (both axes, all actions) over the sum of the ``K + 1`` norms, the last bin holding every lag
  ``>= K``; the half lag is the first lag at which the cumulative share reaches one half (``K``: only in
  the last bin). How the older actions enter (``tail``):

  - ``"dyadic"`` (the default): the means of the actions over the lag bins ``[K, 2K)``, ``[2K, 4K)``,
    ``[4K, 8K)`` ... up to the horizon ``H`` (default ``8K``); a bin's coefficient is the summed gain of its
    lags, and the last bin's gain is the sum of the bins' gains. Lags older than ``H`` are absorbed by the
    oldest bin, which belongs to the last bin anyway.
  - ``"flat"``: one mean over the lags ``[K, H)``. With smooth actions (a random walk, as the rigs and
    ``jaxsoft collect`` use) it cannot follow a decaying response and lag ``K - 1`` takes up what it
    misses: on a first-order lag with a 0.95 pole per period it shows 0.30 instead of 0.60 beyond ``K = 10``
    and 0.33 instead of 0.03 at lag 9, where the dyadic bins give 0.59 and 0.04 (``tests/recordings``).
  - ``"none"``: the lags ``0 .. K`` one by one and nothing older; the last bin is lag ``K`` alone, which takes
    up the older lags only as far as the actions' own correlation carries them (a truncated FIR).

* **Cubic residual**: a memory-free map ``actions[t] -> positions[t + 1]``, every monomial of the actions
  up to degree 3, fitted on the first ``1 - holdout`` of each segment and evaluated on the rest: the mean
  of ``100 |error| / side`` (jaxsoft's tracking-error definition; ``side`` is the largest span of the
  positions in the data).
* **ARX prediction**: ``p[t+1] = sum_{i<na} A_i p[t-i] + sum_{j<nb} B_j a[t-j] + c``, fitted on the same
  training part; on the held-out part, the one-step error (measured past positions) and the free-run error
  (the model's own past positions from the start of the held-out part of each segment), same units.

Everything is numpy least squares (``lstsq``) on the host; nothing here is jitted.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from .._errors import DatasetError

__all__ = [
    "DEFAULT_LAGS",
    "TAILS",
    "arx_errors_pct",
    "cubic_residual_pct",
    "fingerprint",
    "fir_shares",
    "lag_design",
    "tail_bins",
]

DEFAULT_LAGS = 10
DEFAULT_HOLDOUT = 0.2
DEFAULT_ARX = (2, 2)
TAILS = ("dyadic", "flat", "none")

Segments = Sequence[tuple[np.ndarray, np.ndarray]]


def _segments(segments: Segments) -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    for k, (a, p) in enumerate(segments):
        a = np.asarray(a, np.float64)
        p = np.asarray(p, np.float64)
        if a.ndim != 2 or p.ndim != 2 or p.shape[0] != a.shape[0] + 1:
            raise DatasetError(f"segment {k}: need actions (T, m) and positions (T + 1, d), got {a.shape} and {p.shape}")
        out.append((a, p))
    if not out:
        raise DatasetError("no segments to fingerprint")
    dims = {(a.shape[1], p.shape[1]) for a, p in out}
    if len(dims) > 1:
        raise DatasetError(f"the segments have different (act, obs) dimensions {sorted(dims)}")
    return out


def _span(segs) -> tuple[np.ndarray, np.ndarray, float]:
    allp = np.concatenate([p for _, p in segs])
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    span = hi - lo
    if np.any(span <= 0):
        raise DatasetError(f"the positions do not move along axis {int(np.argmin(span))}; no working space")
    return (lo + hi) / 2, span, float(span.max())


def tail_bins(lags: int, horizon: int, tail: str = "dyadic") -> list[tuple[int, int]]:
    """The bins ``[lo, hi)`` of lags older than ``K = lags`` that make the last FIR bin: ``[K, 2K), [2K, 4K),
    ...`` cut at ``horizon`` (``"dyadic"``), ``[K, horizon)`` (``"flat"``) or none (``"none"``)."""
    if tail == "none":
        return []
    if tail == "flat":
        return [(int(lags), int(horizon))]
    bins, lo, width = [], int(lags), int(lags)
    while lo < horizon:
        hi = min(lo + width, int(horizon))
        bins.append((lo, hi))
        lo, width = hi, 2 * width
    return bins


def lag_design(a: np.ndarray, t: np.ndarray, lags: Sequence[int], bins: Sequence[tuple[int, int]]) -> np.ndarray:
    """Regression rows for times ``t``: ``a[t - k]`` for each ``k`` in ``lags`` (negative: a lead), the mean
    of ``a[t - hi + 1 .. t - lo]`` for each bin ``[lo, hi)`` of lags, and a constant 1."""
    cum = np.concatenate([np.zeros((1, a.shape[1])), np.cumsum(a, axis=0)])  # cum[i] = sum a[:i]
    cols = [a[t - k] for k in lags]
    cols += [(cum[t - lo + 1] - cum[t - hi + 1]) / (hi - lo) for lo, hi in bins]
    cols.append(np.ones((t.size, 1)))
    return np.concatenate(cols, axis=1)


def lag_rows(segs, lags: Sequence[int], bins, centre, side) -> tuple[np.ndarray, np.ndarray]:
    """``(X, Y)``: the :func:`lag_design` rows of every segment with a full history inside it (and the
    leads' actions), ``Y`` the positions ``(p[t + 1] - centre) / side``.

    Raises:
        DatasetError: fewer than two rows per coefficient.
    """
    m = segs[0][0].shape[1]
    oldest = max([*lags, *(hi - 1 for _, hi in bins)])
    lead = max(0, -min(lags))
    xs, ys = [], []
    for a, p in segs:
        t = np.arange(oldest, a.shape[0] - lead)
        if t.size:
            xs.append(lag_design(a, t, lags, bins))
            ys.append((p[t + 1] - centre) / side)
    n_feat = m * (len(lags) + len(bins)) + 1
    n_rows = sum(x.shape[0] for x in xs)
    if n_rows < 2 * n_feat:
        longest = max(a.shape[0] for a, _ in segs)
        raise DatasetError(f"too few samples for the FIR: {n_rows} rows with a full history of {oldest + 1} "
                           f"periods (longest segment {longest}) for {n_feat} coefficients; "
                           "give more data or a shorter horizon")
    return np.concatenate(xs), np.concatenate(ys)


def fir_shares(segments: Segments, lags: int = DEFAULT_LAGS, horizon: int | None = None,
               tail: str = "dyadic") -> dict:
    """The FIR fingerprint (module docstring).

    Args:
        segments: ``[(actions (T, m), positions (T + 1, d)), ...]``.
        lags: ``K``; the last of the ``K + 1`` bins holds every lag ``>= K``.
        horizon: the oldest lag + 1 in the tail (default ``8 K``; unused with ``tail="none"``).
        tail: ``"dyadic"``, ``"flat"`` or ``"none"`` (module docstring).

    Returns:
        ``shares`` (``K + 1``), ``gain_norms`` (per fraction of the side), ``share_lag0``,
        ``share_lags_0_3``, ``share_beyond`` (the last bin), ``half_lag``, ``lags``, ``horizon``, ``tail``,
        ``tail_bins``, ``r2`` (of the fit) and ``n_rows``.
    """
    K = int(lags)
    if tail not in TAILS:
        raise DatasetError(f"FIR tail must be one of {TAILS}, got {tail!r}")
    H = (K + 1 if tail == "none" else 8 * K) if horizon is None else int(horizon)
    if K < 1 or (tail != "none" and H <= K):
        raise DatasetError(f"FIR: need lags >= 1 and horizon > lags, got lags={K}, horizon={H}")
    segs = _segments(segments)
    centre, _, side = _span(segs)
    bins = tail_bins(K, H, tail)
    lag_list = list(range(K + 1 if tail == "none" else K))
    X, Y = lag_rows(segs, lag_list, bins, centre, side)
    coef, *_ = np.linalg.lstsq(X, Y, rcond=None)
    resid = Y - X @ coef
    r2 = 1.0 - float(np.sum(resid ** 2) / np.sum((Y - Y.mean(axis=0)) ** 2))
    m = segs[0][0].shape[1]
    blocks = [coef[i * m:(i + 1) * m].T for i in range(len(lag_list) + len(bins))]  # each (d, m)
    gains = blocks[:K] + [sum(blocks[K:])]
    norms = np.array([np.linalg.norm(g) for g in gains])
    total = float(norms.sum())
    if total <= 0:
        raise DatasetError("FIR: the positions do not respond to the actions at all (every gain is zero)")
    shares = norms / total
    half = int(np.argmax(np.cumsum(shares) >= 0.5 - 1e-12))
    return {
        "lags": K, "horizon": H if tail != "none" else K + 1, "tail": tail, "tail_bins": [list(b) for b in bins],
        "shares": shares.tolist(), "gain_norms": norms.tolist(),
        "share_lag0": float(shares[0]), "share_lags_0_3": float(shares[:min(4, K)].sum()),
        "share_beyond": float(shares[K]), "half_lag": half, "r2": r2, "n_rows": int(X.shape[0]),
    }


def _monomials(a: np.ndarray, degree: int) -> np.ndarray:
    cols = [np.ones((a.shape[0], 1))]
    for d in range(1, degree + 1):
        for combo in itertools.combinations_with_replacement(range(a.shape[1]), d):
            cols.append(np.prod(a[:, combo], axis=1, keepdims=True))
    return np.concatenate(cols, axis=1)


def _split(T: int, holdout: float) -> int:
    return round(T * (1.0 - holdout))


def _error_pct(e: np.ndarray, side: float) -> float:
    return float(np.mean(100.0 * np.linalg.norm(e, axis=1) / side))


def cubic_residual_pct(segments: Segments, holdout: float = DEFAULT_HOLDOUT, degree: int = 3) -> dict:
    """The memory-free map's held-out residual (module docstring): ``residual_pct``, ``train_rows``,
    ``test_rows``, ``degree``."""
    segs = _segments(segments)
    _, _, side = _span(segs)
    tr_x, tr_y, te_x, te_y = [], [], [], []
    for a, p in segs:
        s = _split(a.shape[0], holdout)
        X = _monomials(a, degree)
        tr_x.append(X[:s]), tr_y.append(p[1:s + 1]), te_x.append(X[s:]), te_y.append(p[s + 1:])
    Xtr, Ytr, Xte, Yte = (np.concatenate(v) for v in (tr_x, tr_y, te_x, te_y))
    if Xtr.shape[0] < 2 * Xtr.shape[1] or Xte.shape[0] < 1:
        raise DatasetError(f"too few samples for the cubic map: {Xtr.shape[0]} to fit {Xtr.shape[1]} "
                           f"coefficients, {Xte.shape[0]} held out")
    coef, *_ = np.linalg.lstsq(Xtr, Ytr, rcond=None)
    return {"residual_pct": _error_pct(Yte - Xte @ coef, side), "train_rows": int(Xtr.shape[0]),
            "test_rows": int(Xte.shape[0]), "degree": int(degree)}


def _arx_row(p_hist: np.ndarray, a_hist: np.ndarray) -> np.ndarray:
    """Features of one step: positions newest first ``(na, d)``, actions newest first ``(nb, m)``."""
    return np.concatenate([p_hist.reshape(-1), a_hist.reshape(-1), [1.0]])


def _arx_design(a, p, t, na, nb):
    # row for predicting p[t + 1]: p[t], p[t-1], ..., p[t-na+1]; a[t], ..., a[t-nb+1]
    P = np.concatenate([p[t - i] for i in range(na)], axis=1)
    A = np.concatenate([a[t - j] for j in range(nb)], axis=1)
    return np.concatenate([P, A, np.ones((t.size, 1))], axis=1)


def arx_errors_pct(segments: Segments, orders: tuple[int, int] = DEFAULT_ARX,
                   holdout: float = DEFAULT_HOLDOUT, k_step: int | None = None) -> dict:
    """The linear ARX model's held-out errors (module docstring): ``one_step_pct``, ``free_run_pct``,
    ``orders`` ``[na, nb]``, ``spectral_radius`` of its autoregressive part and ``stable`` (< 1),
    ``train_rows``, ``test_rows``; with ``k_step`` also ``k_step_pct``: the error of ``p[t + k]`` predicted
    from the measured positions up to ``t`` and the model's own after, for every held-out ``t``."""
    na, nb = (int(v) for v in orders)
    if na < 1 or nb < 1:
        raise DatasetError(f"ARX orders must be >= 1, got {orders}")
    segs = _segments(segments)
    _, _, side = _span(segs)
    first = max(na, nb) - 1
    tr_x, tr_y, tests = [], [], []
    for a, p in segs:
        T = a.shape[0]
        s = max(_split(T, holdout), first)
        t_tr = np.arange(first, s)
        if t_tr.size:
            tr_x.append(_arx_design(a, p, t_tr, na, nb))
            tr_y.append(p[t_tr + 1])
        if s < T:
            tests.append((a, p, s))
    if not tr_x or not tests:
        raise DatasetError("too few samples for the ARX model (nothing to fit or nothing held out)")
    Xtr, Ytr = np.concatenate(tr_x), np.concatenate(tr_y)
    if Xtr.shape[0] < 2 * Xtr.shape[1]:
        raise DatasetError(f"too few samples for the ARX model: {Xtr.shape[0]} rows for {Xtr.shape[1]} coefficients")
    coef, *_ = np.linalg.lstsq(Xtr, Ytr, rcond=None)  # (features, d)
    d = Ytr.shape[1]
    A_blocks = [coef[i * d:(i + 1) * d].T for i in range(na)]
    companion = np.zeros((na * d, na * d))
    companion[:d] = np.concatenate(A_blocks, axis=1)
    companion[d:, :-d] = np.eye((na - 1) * d)
    radius = float(np.max(np.abs(np.linalg.eigvals(companion))))
    one, free, ahead = [], [], []
    with np.errstate(over="ignore", invalid="ignore"):
        for a, p, s in tests:
            T = a.shape[0]
            t = np.arange(s, T)
            one.append(p[t + 1] - _arx_design(a, p, t, na, nb) @ coef)
            sim = p.copy()
            for tt in range(s, T):  # free run: the model's own positions after s
                sim[tt + 1] = _arx_row(sim[tt - np.arange(na)], a[tt - np.arange(nb)]) @ coef
            free.append(p[s + 1:] - sim[s + 1:])
            for t0 in range(s, T - int(k_step or 0) + 1) if k_step else ():
                run = p.copy()  # measured up to t0, the model's own positions after
                for tt in range(t0, t0 + int(k_step)):
                    run[tt + 1] = _arx_row(run[tt - np.arange(na)], a[tt - np.arange(nb)]) @ coef
                ahead.append(p[t0 + int(k_step)] - run[t0 + int(k_step)])
    free_pct = _error_pct(np.concatenate(free), side)
    extra = {}
    if k_step:
        k_pct = _error_pct(np.stack(ahead), side) if ahead else float("nan")
        extra = {"k_step": int(k_step), "k_step_pct": k_pct if np.isfinite(k_pct) else float("inf")}
    return {**extra,
        "one_step_pct": _error_pct(np.concatenate(one), side),
        "free_run_pct": free_pct if np.isfinite(free_pct) else float("inf"),
        "orders": [na, nb], "spectral_radius": radius, "stable": bool(radius < 1.0),
        "train_rows": int(Xtr.shape[0]), "test_rows": int(sum(a.shape[0] - s for a, _, s in tests)),
    }


def _fir_definition(fir: dict) -> str:
    K = fir["lags"]
    if fir["tail"] == "none":
        older = f"lags 0..{K} one by one and nothing older (the last bin is lag {K} alone)"
    else:
        older = (f"lags 0..{K - 1} one by one and the means of the actions over the lag bins {fir['tail_bins']} "
                 f"(the last bin sums their gains: every lag >= {K})")
    return (f"least squares of positions[t+1] (a fraction of the working space's side) on the actions of {older}, "
            "and a constant; share = each bin's gain (Frobenius norm over both axes and all actions) over the sum")


def fingerprint(segments: Segments, *, lags: int = DEFAULT_LAGS, horizon: int | None = None,
                tail: str = "dyadic", holdout: float = DEFAULT_HOLDOUT,
                arx_orders: tuple[int, int] = DEFAULT_ARX, period_s: float | None = None) -> dict:
    """The memory of a dataset: the FIR shares, the cubic map's residual and the ARX errors (module
    docstring) in one JSON-ready dict, with ``n_samples``, ``n_segments``, ``period_s``, the working space
    (``span`` per axis and ``side``, in the positions' units) and the ``definitions`` in words.

    Args:
        segments: ``[(actions (T, m), positions (T + 1, d)), ...]`` (one dataset: a list of one).
        lags: the FIR's ``K`` (:func:`fir_shares`).
        horizon: the FIR's tail horizon (periods).
        tail: the FIR's tail (:func:`fir_shares`).
        holdout: the held-out fraction at the end of each segment (cubic map and ARX).
        arx_orders: ``(na, nb)``.
        period_s: the control period (only recorded, and used to give the half lag in s).
    """
    if not 0.0 < holdout < 1.0:
        raise DatasetError(f"holdout must lie in (0, 1), got {holdout}")
    segs = _segments(segments)
    _, span, side = _span(segs)
    fir = fir_shares(segs, lags, horizon, tail)
    if period_s is not None:
        fir["half_lag_s"] = float(fir["half_lag"] * period_s)
    return {
        "n_samples": int(sum(a.shape[0] for a, _ in segs)),
        "n_segments": len(segs),
        "period_s": None if period_s is None else float(period_s),
        "act_dim": int(segs[0][0].shape[1]), "obs_dim": int(segs[0][1].shape[1]),
        "span": span.tolist(), "side": side,
        "fir": fir,
        "cubic": cubic_residual_pct(segs, holdout),
        "arx": arx_errors_pct(segs, arx_orders, holdout),
        "definitions": {
            "fir": _fir_definition(fir),
            "cubic": f"memory-free cubic map actions[t] -> positions[t+1], fitted on the first {1 - holdout:.0%} "
                     "of each segment; mean 100 |error| / side on the rest",
            "arx": (f"linear ARX (na, nb) = {tuple(arx_orders)}, same split: one-step (measured past positions) "
                    "and free-run (its own past positions) mean 100 |error| / side on the rest"),
        },
    }
