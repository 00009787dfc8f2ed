"""The memory fingerprint on synthetic linear systems with known impulse responses, and its plot."""

from __future__ import annotations

import numpy as np
import pytest
from _rec_helpers import B2, analytic_shares, first_order_rows, smooth_actions

from jaxsoft._errors import DatasetError
from jaxsoft.recordings import arx_errors_pct, cubic_residual_pct, fingerprint, fir_shares, plot_fir_shares
from jaxsoft.recordings._fingerprint import tail_bins


def _dataset(y: np.ndarray, actions: np.ndarray):
    """Rows ``y_t`` responding to ``a_t`` -> ``(actions (T-1, m), positions (T, d))``: positions[t+1] = y_{t+1}
    at the end of the period of actions[t] = a_{t+1}."""
    return actions[1:], y


def test_a_pure_gain_has_all_its_share_at_lag_0():
    rng = np.random.default_rng(0)
    a = smooth_actions(rng, 3000, 2)
    fir = fir_shares([_dataset(a @ B2.T * 20 + 5, a)])
    assert fir["share_lag0"] == pytest.approx(1.0, abs=1e-9) and fir["half_lag"] == 0
    assert fir["r2"] == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("kind", ["white", "smooth"])
@pytest.mark.parametrize("r", [0.5, 0.8, 0.95])
def test_a_first_order_lag_gives_the_analytic_shares(kind, r):
    rng = np.random.default_rng(int(r * 100))
    T = 5000
    a = rng.uniform(-1, 1, (T, 2)) if kind == "white" else smooth_actions(rng, T, 2)
    y = first_order_rows(a, r, B2, noise=0.002, rng=rng)
    fir = fir_shares([_dataset(y, a)])
    want = analytic_shares(r)
    assert np.allclose(fir["shares"], want, atol=0.02), (np.round(fir["shares"], 3), np.round(want, 3))
    assert fir["share_lags_0_3"] == pytest.approx(want[:4].sum(), abs=0.02)
    cum = np.cumsum(want)  # the half lag, within the shares' tolerance (r = 0.5 puts exactly half at lag 0)
    assert int(np.argmax(cum >= 0.48)) <= fir["half_lag"] <= int(np.argmax(cum >= 0.52))


def test_a_flat_tail_leaks_into_the_last_single_lag_the_dyadic_tail_does_not():
    """The docstring's claim: smooth actions, a 0.95 pole, K = 10."""
    rng = np.random.default_rng(95)
    a = smooth_actions(rng, 5000, 2)
    data = [_dataset(first_order_rows(a, 0.95, B2, noise=0.002, rng=rng), a)]
    want = analytic_shares(0.95)
    dyadic, flat = fir_shares(data), fir_shares(data, tail="flat", horizon=100)
    assert abs(dyadic["share_beyond"] - want[-1]) < 0.02 and abs(dyadic["shares"][9] - want[9]) < 0.02
    assert flat["share_beyond"] < want[-1] - 0.2 and flat["shares"][9] > want[9] + 0.2


def test_tail_bins_and_the_truncated_variant():
    assert tail_bins(10, 80) == [(10, 20), (20, 40), (40, 80)]
    assert tail_bins(10, 100) == [(10, 20), (20, 40), (40, 80), (80, 100)]
    assert tail_bins(10, 80, "flat") == [(10, 80)] and tail_bins(10, 80, "none") == []
    rng = np.random.default_rng(3)
    a = rng.uniform(-1, 1, (4000, 2))
    fir = fir_shares([_dataset(first_order_rows(a, 0.5, B2), a)], tail="none")
    assert len(fir["shares"]) == 11 and fir["shares"][10] == pytest.approx(0.5 ** 10 * 0.5, abs=1e-6 + 1e-3)


def test_segments_keep_their_own_history():
    """Two segments of one system pooled give the shares of each; a concatenation across the seam (where the
    history jumps) would not be allowed to mix them."""
    rng = np.random.default_rng(4)
    parts = []
    for _ in range(2):
        a = rng.uniform(-1, 1, (2500, 2))
        parts.append(_dataset(first_order_rows(a, 0.8, B2, noise=0.001, rng=rng), a))
    pooled = fir_shares(parts)
    assert pooled["n_rows"] == sum(p[0].shape[0] - 79 for p in parts)
    assert np.allclose(pooled["shares"], analytic_shares(0.8), atol=0.02)


def test_cubic_residual_is_zero_for_a_memory_free_cubic_map_and_large_with_memory():
    rng = np.random.default_rng(5)
    a = rng.uniform(-1, 1, (3000, 2))
    y = np.stack([10 * a[:, 0] ** 3 - 3 * a[:, 0] * a[:, 1], 4 * a[:, 1] ** 2 + a[:, 0]], axis=1)
    assert cubic_residual_pct([_dataset(y, a)])["residual_pct"] < 1e-9
    lagged = first_order_rows(a, 0.9, B2)
    assert cubic_residual_pct([_dataset(lagged, a)])["residual_pct"] > 5.0


def test_arx_recovers_a_linear_arx_system():
    rng = np.random.default_rng(6)
    a = smooth_actions(rng, 4000, 2)
    y = first_order_rows(a, 0.8, B2)  # y_t = 0.8 y_{t-1} + 0.2 B a_t: ARX (1, 1) exactly
    arx = arx_errors_pct([_dataset(y, a)], orders=(2, 2))
    assert arx["one_step_pct"] < 1e-8 and arx["free_run_pct"] < 1e-6 and arx["stable"]
    assert arx["spectral_radius"] == pytest.approx(0.8, abs=1e-6)


def test_fingerprint_collects_the_three_and_their_definitions(tmp_path):
    rng = np.random.default_rng(7)
    a = smooth_actions(rng, 3000, 3)
    B = np.array([[1.0, -0.5, 0.2], [0.1, 0.9, -0.7]])
    fp = fingerprint([_dataset(first_order_rows(a, 0.6, B, noise=0.001, rng=rng), a)], period_s=0.3)
    assert fp["act_dim"] == 3 and fp["obs_dim"] == 2 and fp["n_segments"] == 1 and fp["n_samples"] == 2999
    assert fp["fir"]["half_lag_s"] == pytest.approx(0.3 * fp["fir"]["half_lag"])
    assert {"fir", "cubic", "arx"} <= set(fp["definitions"])
    png = plot_fir_shares([fp, fp], tmp_path / "fig" / "fir.png", labels=["a", "b"])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_guards():
    rng = np.random.default_rng(8)
    a = rng.uniform(-1, 1, (50, 2))
    with pytest.raises(DatasetError, match="too few samples for the FIR"):
        fir_shares([_dataset(first_order_rows(a, 0.5, B2), a)])
    with pytest.raises(DatasetError, match="do not move"):
        fir_shares([(a[1:], np.zeros((50, 2)))])
    with pytest.raises(DatasetError, match="different"):
        fir_shares([(a[1:], np.ones((50, 2))), (a[1:, :1], np.ones((50, 2)))])
    with pytest.raises(DatasetError, match="tail must be one of"):
        fir_shares([(a[1:], a)], tail="exp")
