"""``identify``: fit the pneumatic plant (the paper's four chambers, or any :class:`~jaxsoft.ChamberLayout`) to a
dataset, report what the data can and cannot inform, and
compare the twin's held-out predictions with baselines fitted on the same split.

Held-out figures, each the mean of ``100 |error| / side`` over the held-out periods, ``side`` the largest span
of the data's positions (jaxsoft's tracking-error definition, as ``jaxsoft fingerprint``):

* **twin**: free run = the fitted plant run from rest on every action of the data (its memory is the
  plant's), through the observation map; k-step = that free run corrected by its error at ``t`` (the
  output-disturbance update of model-predictive control): ``p(t + k) ~ twin(t + k) + p(t) - twin(t)``;
* **LSTM forward model** (``_lstm_forward``): the same two figures from its own predictions;
* **ARX** (``jaxsoft.recordings.arx_errors_pct``): free run from the start of the held-out part, and k-step
  from the measured positions up to ``t``;
* **cubic map** (``jaxsoft.recordings.cubic_residual_pct``): memory-free, it uses no past position, so its
  k-step figure is its free-run one.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Callable

import jax.numpy as jnp
import numpy as np

from ..learn._dataset import workspace_of
from ..plants._pneumatic import PAPER_LAYOUT, ChamberLayout, FourChamberParams
from ..recordings._fingerprint import arx_errors_pct, cubic_residual_pct, fingerprint
from ._coords import MEMORY_NAMES, ObservationMap

#: The body's memory parameters in the fit table (the line model's third branch with the memory model's).
BODY_MEMORY_NAMES = (*MEMORY_NAMES, "prony3_ratio", "prony3_tau_s")
from ._fit import (FULL, QUICK, FitConfig, check_data, default_layout, fit_plant, parameter_table, static_gains,
                   uncertainty)
from ._lstm_forward import QUICK_FORWARD, ForwardConfig, fit_forward_lstm


@dataclasses.dataclass(frozen=True)
class IdentifyResult:
    """What :func:`identify` found.

    Attributes:
        params: the twin (``FourChamberParams``, one robot, plant frame).
        observation_map: plant frame to the data's (:class:`ObservationMap`).
        model: the plant model fitted; ``period_s``: the control period (s).
        parameters: per fitted scalar ``value``, ``sd`` (null where not identifiable), ``relative_sd``,
            ``identifiable``, ``reason`` (``_fit.parameter_table``).
        non_identifiable: labels of the scalars the data cannot inform (not results).
        fit: solver steps, convergence, residual std ``sigma_mm``, flat directions, singular values, the
            covariance of the fit coordinates (``labels``, ``covariance_z``), the ``static_gains``, sizes.
        prediction: held-out ``free_run_pct`` and ``k_step_pct`` per model (module docstring).
        fingerprints: the data's and the twin's fingerprint (``jaxsoft.fingerprint``).
        heldout: ``t`` (period index), measured ``positions``, ``twin`` and ``lstm`` predictions over the
            held-out part (mm), for plots.
        wall_s: seconds per stage.
        layout: the robot's chambers (:class:`~jaxsoft.ChamberLayout`) the twin was fitted with.
    """

    params: FourChamberParams
    observation_map: ObservationMap
    model: str
    period_s: float
    parameters: dict
    non_identifiable: list
    fit: dict
    prediction: dict
    fingerprints: dict
    heldout: dict
    wall_s: dict
    layout: ChamberLayout = PAPER_LAYOUT

    def to_json(self) -> dict:
        """Everything but the held-out arrays, JSON-ready."""
        from ..plants._robot_file import params_to_json

        return {"model": self.model, "period_s": self.period_s, "chambers": self.layout.to_json(),
                "params": params_to_json(self.params),
                "observation_map": self.observation_map.to_json(), "parameters": self.parameters,
                "non_identifiable": self.non_identifiable, "fit": self.fit, "prediction": self.prediction,
                "fingerprints": self.fingerprints, "wall_s": self.wall_s}


def _err_pct(e: np.ndarray, side: float) -> float:
    return float(np.mean(100.0 * np.linalg.norm(e, axis=-1) / side))


def _k_step_pct(pred: np.ndarray, meas: np.ndarray, k: int, side: float) -> float:
    """Error of ``pred(t + k) + meas(t) - pred(t)`` against ``meas(t + k)`` (rows are consecutive periods)."""
    corrected = pred[k:] + meas[:-k] - pred[:-k]
    return _err_pct(meas[k:] - corrected, side)


def identify(positions, actions, *, period_s: float, model: str = "memory", quick: bool = False,
             config: FitConfig | None = None, forward: ForwardConfig | None = None,
             base: FourChamberParams | None = None, baselines: bool = True, layout: ChamberLayout | None = None,
             log: Callable[[str], None] = lambda s: None) -> IdentifyResult:
    """Fit the four-chamber plant's physical parameters to one dataset by least squares (``_fit``), and
    compare the twin with baselines on the held-out part (module docstring).

    Args:
        positions: ``(T + 1, 2)`` tip positions (mm), ``positions[t + 1]`` at the end of period ``t``.
        actions: ``(T, m)`` actions in [-1, 1], one per action of the chamber layout.
        period_s: the control period (s).
        model: the plant model to fit (``"memory"``, ``"line"``: the default plant's, with the pneumatic line's
            lag and a third relaxation branch, or ``"quasi_static"``).
        quick: small sizes (``QUICK`` and ``QUICK_FORWARD``), for tests and a first look.
        config: the fit's sizes (overrides ``quick``); forward: the LSTM forward model's.
        base: the robot whose unfitted parameters (length, mass, rig) the twin keeps and whose fitted ones
            start the search; default the mold's nominal robot.
        baselines: fit the LSTM forward model too (the cubic map and ARX always run; they take a second).
        layout: the robot's chambers (:class:`~jaxsoft.ChamberLayout`); default the paper's four for 2 actions,
            else ``m`` chambers evenly spaced with one action each (``_fit.default_layout``).
        log: called with one line per stage (a progress report).

    Returns:
        An :class:`IdentifyResult`.

    Raises:
        DatasetError: data the plant cannot take (a number of actuators other than the layout's actions),
            non-finite values, too few samples.
        ConfigError: a bad period or model.

    Examples:
        >>> import jax, jaxsoft
        >>> from jaxsoft.identify import identify
        >>> plant = jaxsoft.FourChamberRobot(period_s=0.3)
        >>> a, p = jaxsoft.collect(plant, jaxsoft.named_robot("beta1"), jax.random.PRNGKey(0), n_samples=600)
        >>> result = identify(p, a, period_s=0.3, quick=True, baselines=False)  # doctest: +SKIP
        >>> result.prediction["twin"]["free_run_pct"] < result.prediction["cubic"]["free_run_pct"]  # doctest: +SKIP
        True
    """
    config = (QUICK if quick else FULL) if config is None else config
    forward = (QUICK_FORWARD if quick else ForwardConfig()) if forward is None else forward
    a, p = check_data(positions, actions, period_s, model, config, layout)
    layout = default_layout(a.shape[1]) if layout is None else layout
    T = a.shape[0]
    n_train = round(T * (1.0 - config.holdout))
    side = float(np.max(p.max(0) - p.min(0)))
    walls = {}
    t0 = time.perf_counter()
    fit, sim = fit_plant(a, p, period_s=period_s, model=model, config=config, base=base, layout=layout, log=log)
    walls["fit"] = time.perf_counter() - t0
    unc = uncertainty(fit, config.flat_rtol, config.flat_loading)
    table = parameter_table(fit, unc)
    non_ident = [k for k, v in table.items() if not v["identifiable"]]

    t1 = time.perf_counter()
    log("held-out evaluation: the twin's free run, the cubic map, ARX")
    twin_all = np.asarray(fit.observation_map.apply(sim(fit.params, jnp.asarray(a, jnp.float32))), np.float64)
    twin_positions = np.concatenate([np.asarray(fit.observation_map.offset_mm, np.float64)[None], twin_all])
    meas_te = p[n_train + 1:]
    twin_te = twin_positions[n_train + 1:]
    k = config.k_step
    # the k-step correction needs the prediction at t too: include the last fitted period
    pred = {"twin": {"free_run_pct": _err_pct(meas_te - twin_te, side),
                     "k_step_pct": _k_step_pct(twin_positions[n_train:], p[n_train:], k, side)}}
    cub = cubic_residual_pct([(a, p)], config.holdout)
    pred["cubic"] = {"free_run_pct": cub["residual_pct"], "k_step_pct": cub["residual_pct"]}
    arx = arx_errors_pct([(a, p)], (2, 2), config.holdout, k_step=k)
    pred["arx"] = {"free_run_pct": arx["free_run_pct"], "k_step_pct": arx["k_step_pct"],
                   "one_step_pct": arx["one_step_pct"], "stable": arx["stable"]}
    heldout = {"t": np.arange(n_train + 1, T + 1), "positions": meas_te, "twin": twin_te, "lstm": None}
    walls["baselines"] = time.perf_counter() - t1
    if baselines:
        t2 = time.perf_counter()
        log(f"LSTM forward model (hidden {forward.hidden}, early stopping, at most {forward.max_epochs} epochs)")
        lstm = fit_forward_lstm(a, p, n_train, forward)
        lp = lstm["predictions"]
        lp_k = np.concatenate([p[n_train:n_train + 1], lp])  # at t = n_train its "prediction" is the measurement
        pred["lstm"] = {"free_run_pct": _err_pct(meas_te - lp, side),
                        "k_step_pct": _k_step_pct(lp_k, p[n_train:], k, side),
                        "epochs": lstm["epochs"], "best_epoch": lstm["best_epoch"]}
        heldout["lstm"] = lp
        walls["lstm"] = time.perf_counter() - t2
    t3 = time.perf_counter()
    log("fingerprints of the data and of the twin")
    fps = {"data": fingerprint([(a, p)], period_s=period_s, holdout=config.holdout),
           "twin": fingerprint([(a, twin_positions)], period_s=period_s, holdout=config.holdout)}
    walls["fingerprints"] = time.perf_counter() - t3
    fit_info = {"steps": fit.steps, "converged": fit.converged, "max_steps": config.max_steps,
                "starts": list(fit.starts),
                "sigma_mm": unc["sigma_mm"], "n_residuals": unc["n_residuals"], "n_coordinates": unc["n_coordinates"],
                "singular_values": unc["singular_values"], "flat_rtol": unc["flat_rtol"],
                "flat_directions": unc["flat_directions"], "config": dataclasses.asdict(config),
                "labels": unc["labels"], "covariance_z": unc["covariance_z"], "static_gains": static_gains(unc),
                "n_samples": int(T), "n_fitted": int(n_train), "n_held_out": int(T - n_train), "side": side,
                "plant_workspace": workspace_of(fit.observation_map.invert(p)),
                "memory_names": [n for n in BODY_MEMORY_NAMES if any(k.startswith(n) for k in table)]}
    return IdentifyResult(params=fit.params, observation_map=fit.observation_map, model=model, layout=layout,
                          period_s=float(period_s), parameters=table, non_identifiable=non_ident, fit=fit_info,
                          prediction=pred, fingerprints=fps, heldout=heldout,
                          wall_s={k: round(v, 2) for k, v in walls.items()})
