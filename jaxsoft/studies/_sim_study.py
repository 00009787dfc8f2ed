"""The paper's simulation study (section V-D): hybrid vs CC controller on 25 simulated 1-DOF arms.

Protocol (``docs/concepts/sim-study.md``; the paper and the authors' sister code where they say, stated
choices where they do not):

1. **Data**: 1000 control periods (1 Hz) of random smooth actuation on the nominal arm (E 10 kPa,
   nu 0.5; the 4-link PRB chain ``SoftArm()``, actuation noise +-0.05): a random walk with steps of at
   most ``data_max_delta`` reflected into ``data_action_range`` (positive actions bend the arm into its
   working space 0..2.4 rad; the upper bound 0.75 bends the nominal arm statically to about 2.9 rad,
   a little beyond the working space). Both controllers learn from this one run.
2. **CC controller**: ``B, C, K`` of the one-angle model identified on that run
   (:func:`jaxsoft.controllers._cc.identify_cc`, started from the first-principles one-link values of the nominal
   arm's data sheet); the integral gain ``I`` chosen on the nominal arm by a grid search on a *tuning*
   trajectory (not the test trajectory), 12 trials per gain (see ``SimStudyConfig.tune_trials``).
3. **Hybrid**: the LSTM (Eq. 2, obs and action 1-D) trained on the run (70/10/20 split, early stopping);
   the kinematics controller (``K`` 1x1, positions normalised by the 2.4 rad working space, no offset:
   the arm's static map passes through the origin); ``w = 0.1`` as in the paper. The LSTM alone
   (``w = 0``) is reported too.
4. **Test**: an 80-step desired angle trajectory in 0..2.4 rad, 3 trials (independent noise) per arm on
   each of the 25 arms ``jaxsoft.arm_grid()``; the three controllers see the same noise in a trial.
   Error per step ``|q_{t+1} - qbar_{t+1}| / 2.4 rad`` (``jaxsoft.loop._metrics``), mean +- std over all steps,
   trials and arms, in %.

All closed loops (tuning and test, every controller) go through one compiled function: a *study
controller* that evaluates the CC law and the hybrid every tick and applies the one its run selects
(``use_cc``), vmapped over runs in fixed-size chunks by the run engine (``jaxsoft.loop._engine.run_grid``). This
costs one LSTM evaluation per CC run but compiles the 4-link plant inside a closed loop only once.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..plants._arm import ARM_WORKSPACE_RAD, SoftArm, arm_params
from ..controllers._cc import CCController, CCModel, CCParams, IdentifyConfig, cc_model_from_arm, cc_params, identify_cc
from ..loop._engine import run_grid
from ..controllers._factory import make_hybrid
from ..controllers._hybrid import HybridController, HybridParams, hybrid_params
from ..controllers._kinematics import KinematicsController
from ..controllers._lstm import LSTMConfig
from ..loop._metrics import ARM_ERROR_DEFINITION, step_errors_pct, summarise
from ..plants._robots import ARM_E_PA, ARM_NU, arm_grid
from ..plants._rollout import random_smooth_actions, rollout
from ..learn._train import TrainConfig, train_lstm

__all__ = ["SimStudyConfig", "run_sim_study", "nominal_arm_data", "evaluation_trajectory", "tuning_trajectory", "PAPER_SIM_STUDY"]

#: The paper's figures (mean, std, % of the working space).
PAPER_SIM_STUDY = {"Hybrid": (2.8, 3.4), "CC": (3.0, 3.9)}

CONTROLLERS = ("CC", "Hybrid", "LSTM")


def evaluation_trajectory(n_steps: int = 80) -> np.ndarray:
    """The desired angle of the test, ``(n_steps, 1)`` rad: ``qbar(s) = 1.1 (1 - cos 2 pi s) + 0.2 sin^2(3 pi s)``,
    ``s = (t + 1) / n_steps``: from rest up to 2.4 rad at mid-run (a shoulder on the way up and down) and
    back to 0. Row ``t`` is the target of tick ``t``."""
    s = np.arange(1, n_steps + 1) / n_steps
    q = 1.1 * (1.0 - np.cos(2 * np.pi * s)) + 0.2 * np.sin(3 * np.pi * s) ** 2
    return np.clip(q, 0.0, ARM_WORKSPACE_RAD)[:, None]


def tuning_trajectory(n_steps: int = 80) -> np.ndarray:
    """The trajectory the CC integral gain is tuned on, ``(n_steps, 1)`` rad, a different shape from the
    test: two humps, ``qbar(s) = 0.9 (1 - cos 4 pi s) + 0.4 s``, up to about 2.1 rad."""
    s = np.arange(1, n_steps + 1) / n_steps
    q = 0.9 * (1.0 - np.cos(4 * np.pi * s)) + 0.4 * s
    return np.clip(q, 0.0, ARM_WORKSPACE_RAD)[:, None]


@dataclasses.dataclass(frozen=True)
class SimStudyConfig:
    """Everything that fixes the study (``quick`` changes only sizes, never the protocol).

    Attributes:
        n_data: control periods of random actuation on the nominal arm (1000 in the paper).
        data_max_delta: largest change of the action between adjacent periods.
        data_action_range: ``(low, high)`` of the random actuation.
        period_s: control period (1 s, the sister code's 1 Hz).
        n_steps: targets of the test (and tuning) trajectory (80).
        n_trials: trials per arm and per tuning gain (3).
        arms: indices into ``arm_grid()`` (all 25 by default).
        lstm: the arm's LSTM (1-D positions and actions).
        max_epochs: upper bound of LSTM training (early stopping, patience 5).
        train_lr: Adam learning rate of the LSTM (1e-3, the sister code's).
        w: the hybrid's kinematics weight (0.1, the paper).
        kin_pos_scale_rad: position scale of the kinematics fit (rad per normalised unit).
        identify: settings of the CC identification.
        integral_gains: the grid of ``I / max_torque`` (1 / (rad s)) searched on the nominal arm.
        tune_trials: trials per gain in that search (``None``: ``n_trials``). 12, not 3: on the nominal
            arm the error changes with the gain by about 0.1 % of the working space, less than the spread
            of a 3-trial mean, so a 3-trial search picks a gain by chance (seed 0 picked 0.01, seed 1 0.2);
            with 12 trials both seeds find the shallow minimum at 0.1-0.2.
        chunk: closed-loop runs per compiled call.
        diagnostics: also run, on trial 0 of every arm, the CC with the integral gains
            ``diag_integral_gains`` and the hybrid with the weights ``diag_w``, and all three controllers on
            the nominal arm without actuation noise. They explain the result; nothing is chosen from them.
    """

    n_data: int = 1000
    data_max_delta: float = 0.1
    data_action_range: tuple[float, float] = (0.0, 0.75)
    period_s: float = 1.0
    n_steps: int = 80
    n_trials: int = 3
    arms: tuple[int, ...] = tuple(range(25))
    lstm: LSTMConfig = LSTMConfig(layers=2, window=10, hidden=32, dropout=0.1, obs_dim=1, act_dim=1)
    max_epochs: int = 200
    train_lr: float = 1e-3
    w: float = 0.1
    kin_pos_scale_rad: float = ARM_WORKSPACE_RAD
    identify: IdentifyConfig = IdentifyConfig()
    integral_gains: tuple[float, ...] = (0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5)
    tune_trials: int | None = 12
    chunk: int = 48
    diagnostics: bool = True
    diag_integral_gains: tuple[float, ...] = (0.1, 0.3, 1.0)
    diag_w: tuple[float, ...] = (0.3, 0.5, 1.0)

    @classmethod
    def quick(cls) -> "SimStudyConfig":
        """A smoke version: 5 arms (the corners of the grid and the nominal arm), 1 trial, a small LSTM
        trained at a higher learning rate (1e-2, at most 40 epochs), 4 tuning gains; data, trajectory length and identification as the full run."""
        return cls(
            n_trials=1,
            arms=(0, 4, 12, 20, 24),
            lstm=LSTMConfig(layers=1, window=10, hidden=16, dropout=0.0, obs_dim=1, act_dim=1),
            max_epochs=40,
            train_lr=1e-2,
            integral_gains=(0.0, 0.05, 0.2, 0.5),
            tune_trials=None,
            chunk=16,
            diagnostics=False,
        )


class StudyParams(NamedTuple):
    """Parameters of :class:`StudyController`: both controllers' and which one drives the arm."""

    cc: CCParams
    hybrid: HybridParams
    use_cc: Any  # bool scalar


class StudyState(NamedTuple):
    cc: Any
    hybrid: Any


@dataclasses.dataclass(frozen=True)
class StudyController:
    """The CC controller and the hybrid stepped together; the action applied is the CC one where
    ``params.use_cc`` else the hybrid's, and both record it. One compiled closed loop serves every run."""

    cc: CCController
    hybrid: HybridController

    obs_dim = 1
    act_dim = 1

    def init(self, params: StudyParams, first_observation):
        return StudyState(self.cc.init(params.cc, first_observation), self.hybrid.init(params.hybrid, first_observation))

    def step(self, params: StudyParams, state: StudyState, observation, target):
        s_cc, a_cc = self.cc.step(params.cc, state.cc, observation, target)
        s_h, a_h = self.hybrid.step(params.hybrid, state.hybrid, observation, target)
        a = jnp.where(params.use_cc, a_cc.astype(a_h.dtype), a_h)
        return StudyState(self.cc.observe_action(s_cc, a), self.hybrid.observe_action(s_h, a)), a

    def observe_action(self, state: StudyState, applied_action):
        return StudyState(self.cc.observe_action(state.cc, applied_action),
                          self.hybrid.observe_action(state.hybrid, applied_action))


def _index(tree, idx):
    return jax.tree_util.tree_map(lambda x: jnp.asarray(np.asarray(x)[idx]), tree)


class _Runner:
    """Closed-loop runs of the study controller on arms through the run engine (:func:`jaxsoft.run_grid`),
    every call padded to ``chunk`` runs so that all share one compilation."""

    def __init__(self, plant, controller, hybrid_params: HybridParams, chunk: int):
        self.plant, self.controller, self.chunk = plant, controller, int(chunk)
        self.hybrid_params = hybrid_params
        hyb_axes = HybridParams(None, None, 0, None)
        self.ctrl_axes = StudyParams(cc=0, hybrid=hyb_axes, use_cc=0)

    def __call__(self, arms, cc: CCParams, use_cc, w, targets, keys):
        hp = hybrid_params(self.hybrid_params.offline, self.hybrid_params.online, np.asarray(w, np.float32),
                           self.hybrid_params.switch_step)
        params = StudyParams(cc=cc, hybrid=hp, use_cc=jnp.asarray(np.asarray(use_cc, bool)))
        return run_grid(self.plant, self.controller, arms, params, np.asarray(targets, np.float32),
                        np.asarray(keys), ctrl_axes=self.ctrl_axes, chunk=self.chunk, pad=True)


def _summary(errors) -> dict:
    """Mean and std (%) over every step of the runs ``errors (runs, T)`` whose steps are all finite, and
    the number of runs left out because the plant diverged (a non-finite angle)."""
    errors = np.asarray(errors, np.float64).reshape(-1, np.shape(errors)[-1])
    ok = np.all(np.isfinite(errors), axis=1)
    if not ok.any():
        return {"mean": float("nan"), "std": float("nan"), "diverged_runs": int(errors.shape[0])}
    sm = summarise(errors[ok])
    return {"mean": sm["mean"], "std": sm["std"], "diverged_runs": int((~ok).sum())}


def _stack_cc(p: CCParams, n: int) -> CCParams:
    return CCParams(*(jnp.broadcast_to(jnp.asarray(v), (n,)) for v in p))


def _plot(path: Path, targets, runs: dict, e_pa, nu) -> Path:
    """Fig. 11 in the paper's style: (A) arm shapes 0..2.4 rad; then per controller the desired angle (red),
    the mean over arms and trials (blue) and the band from the lowest to the highest arm (light blue)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from .._plots import BAND_COLOR, DESIRED_COLOR, REAL_COLOR, save_figure

    n = len(runs) + 1
    fig, axes = plt.subplots(1, n, figsize=(3.0 * n, 2.8))
    ax = axes[0]
    L = 0.2
    for th in np.linspace(0.0, ARM_WORKSPACE_RAD, 7):
        s = np.linspace(0.0, L, 50)
        if th < 1e-6:
            x, y = np.zeros_like(s), s
        else:
            rho = L / th
            x, y = rho * (1 - np.cos(s / rho)), rho * np.sin(s / rho)
        ax.plot(x * 100, y * 100, color="0.3", linewidth=1.0)
    ax.set_aspect("equal")
    ax.set_title("(A) arms, 0 to 2.4 rad (CC shapes)", fontsize=8)
    ax.set_xlabel("x (cm)", fontsize=7)
    ax.set_ylabel("z (cm)", fontsize=7)
    steps = np.arange(1, len(targets) + 1)
    for k, (ax, (name, q)) in enumerate(zip(axes[1:], runs.items())):
        per_arm = q.mean(axis=1)  # (arms, T): mean over trials
        ax.fill_between(steps, per_arm.min(0), per_arm.max(0), color=BAND_COLOR, alpha=0.8, linewidth=0)
        ax.plot(steps, targets[:, 0], color=DESIRED_COLOR, linewidth=1.0)
        ax.plot(steps, q.reshape(-1, q.shape[-1]).mean(0), color=REAL_COLOR, linewidth=0.8)
        ax.set_title(f"({chr(66 + k)}) {name}, {len(per_arm)} arms", fontsize=8)
        ax.set_xlabel("step", fontsize=7)
        ax.set_ylabel("angle (rad)", fontsize=7)
        ax.set_ylim(-0.2, ARM_WORKSPACE_RAD + 0.4)
    for a in axes:
        a.tick_params(labelsize=6)
    return save_figure(fig, path, dpi=120)


def _study_keys(seed: int):
    """``(data, train, tune, test)`` keys of a study seed."""
    return jax.random.split(jax.random.PRNGKey(seed), 4)


def study_actions(key, n_periods: int, max_delta: float, action_range) -> jax.Array:
    """The study's random smooth actuation ``(n_periods, 1)``: steps of at most ``max_delta``, reflected into
    ``action_range``, starting at its low end. Shared by the PRB data, the rod data and the fidelity runs."""
    lo, hi = action_range
    return random_smooth_actions(key, n_periods, 1, max_delta, low=lo, high=hi, start=jnp.asarray([lo]))


def data_keys(seed: int):
    """``(actions, plant noise)`` keys of a study seed's data run (PRB arm and rod alike)."""
    return jax.random.split(_study_keys(seed)[0])


def nominal_arm_data(seed: int = 0, config: SimStudyConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The study's dataset: ``config.n_data`` periods of random smooth actuation on the nominal arm.

    Returns ``(positions (T + 1, 1) rad, actions (T, 1))`` (dataset convention), the same arrays
    :func:`run_sim_study` with this seed trains and identifies on.
    """
    cfg = SimStudyConfig() if config is None else config
    plant = SoftArm(period_s=cfg.period_s)
    nominal = arm_params(10e3, 0.5)
    k_act, k_plant = data_keys(seed)
    actions = study_actions(k_act, cfg.n_data, cfg.data_max_delta, cfg.data_action_range)
    obs = jax.jit(rollout, static_argnums=0)(plant, nominal, actions, k_plant)
    p0 = plant.position(nominal, plant.init(nominal))
    positions = np.concatenate([np.asarray(p0)[None], np.asarray(obs)], axis=0)
    return positions, np.asarray(actions)


def _tune_integral_gain(cfg, runner, model, nominal, k_tune):
    """Step 4: the CC controller on the nominal arm and the tuning trajectory, for every integral gain of
    ``cfg.integral_gains`` (per unit max torque), the same noise keys for every gain. Returns ``(gains,
    trials per gain, mean error per gain (%), index of the best finite one)``."""
    max_torque = float(nominal.max_torque)
    gains = np.asarray(cfg.integral_gains, float)
    n_tune_tr = cfg.n_trials if cfg.tune_trials is None else int(cfg.tune_trials)
    n_tune = len(gains) * n_tune_tr
    g_rows = np.repeat(gains, n_tune_tr)
    tune_keys = jax.random.split(k_tune, n_tune_tr)  # the same noise for every gain (common random numbers)
    keys = np.asarray(tune_keys)[np.tile(np.arange(n_tune_tr), len(gains))]
    base = cc_params(model, 0.0, max_torque, cfg.period_s)
    cc_rows = _stack_cc(base, n_tune)._replace(integral_gain=jnp.asarray(g_rows * max_torque, jnp.float32))
    tg_tune = tuning_trajectory(cfg.n_steps)
    arms_tune = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n_tune,)), nominal)
    res = runner(arms_tune, cc_rows, np.ones(n_tune, bool), np.full(n_tune, cfg.w),
                 np.broadcast_to(tg_tune, (n_tune,) + tg_tune.shape), keys)
    err_tune = step_errors_pct(res.true_positions, tg_tune[None]).reshape(len(gains), -1).mean(axis=1)
    best = int(np.argmin(np.where(np.isfinite(err_tune), err_tune, np.inf)))  # a diverged gain never wins
    return gains, n_tune_tr, err_tune, best


def _test_rows(cfg, nominal, i_gain, arm_idx, e_all, nu_all, trial_keys):
    """Step 5's runs: ``(rows, n_main, diag)``. ``rows`` lists per run the arm, noise key, controller
    switch, w, integral gain (per unit max torque) and actuation noise, ordered (arm, trial, controller)
    for the main runs, then the diagnostic runs; ``diag`` holds (label, value, controller, first row,
    number of rows) for each diagnostic group."""
    max_torque = float(nominal.max_torque)
    n_arms, n_tr = len(arm_idx), cfg.n_trials
    rows = {"arm": [], "key": [], "use_cc": [], "w": [], "gain": [], "noise": []}

    def add(arm_pos, trial, controller, gain=i_gain / max_torque, w=cfg.w, noise=None):
        rows["arm"].append(arm_idx[arm_pos])
        rows["key"].append(trial_keys[arm_pos, trial])
        rows["use_cc"].append(controller == "CC")
        rows["w"].append(0.0 if controller == "LSTM" else w)
        rows["gain"].append(gain)
        rows["noise"].append(float(nominal.actuation_noise) if noise is None else noise)

    for i in range(n_arms):
        for t in range(n_tr):
            for name in CONTROLLERS:
                add(i, t, name)
    n_main = len(rows["arm"])
    diag = []
    if cfg.diagnostics:
        for g in cfg.diag_integral_gains:
            diag.append(("integral_gain_per_max_torque", g, "CC", len(rows["arm"]), n_arms))
            for i in range(n_arms):
                add(i, 0, "CC", gain=g)
        for w in cfg.diag_w:
            diag.append(("w", w, "Hybrid", len(rows["arm"]), n_arms))
            for i in range(n_arms):
                add(i, 0, "Hybrid", w=w)
        nominal_arm = (e_all[arm_idx] == 10e3) & (nu_all[arm_idx] == 0.5)
        if np.any(nominal_arm):
            nom_pos = int(np.flatnonzero(nominal_arm)[0])
            for name in CONTROLLERS:
                diag.append(("noise_free_nominal", 0.0, name, len(rows["arm"]), 1))
                add(nom_pos, 0, name, noise=0.0)
    return rows, n_main, diag


def _diagnostics(err_all, diag) -> dict[str, Any]:
    """The diagnostic groups' figures (never used to tune): per label and value, the controller's summary
    and per-arm means."""
    diagnostics: dict[str, Any] = {}
    for label, value, name, start, count in diag:
        e = err_all[start : start + count]
        entry = {"controller": name, **_summary(e), "per_arm_mean": [float(x) for x in e.mean(axis=1)]}
        if label == "noise_free_nominal":
            diagnostics.setdefault(label, {})[name] = _summary(e)
        else:
            diagnostics.setdefault(label, {})[f"{value:g}"] = entry
    return diagnostics


def _figures(err, grid, nominal, arm_idx, e_all, nu_all) -> dict[str, Any]:
    """Per controller the mean and std over every step of every arm and trial (``err``: (arms, trials,
    controllers, steps) in %), diverged runs, and the per-arm table."""
    n_arms, n_tr = err.shape[0], err.shape[1]
    out: dict[str, Any] = {}
    for c, name in enumerate(CONTROLLERS):
        sm = _summary(err[:, :, c].reshape(n_arms * n_tr, -1))
        out[name] = {"mean": sm["mean"], "std": sm["std"]}
        out.setdefault("diverged_runs", {})[name] = sm["diverged_runs"]
    per_arm = []
    for i, a in enumerate(arm_idx):
        row = {"E_pa": float(e_all[a]), "nu": float(nu_all[a]),
               "stiffness_ratio_to_nominal": float(grid.bend_stiffness[a] / nominal.bend_stiffness)}
        for c, name in enumerate(CONTROLLERS):
            sm = _summary(err[i, :, c])
            row[name] = {"mean": sm["mean"], "std": sm["std"]}
        per_arm.append(row)
    out["per_arm"] = per_arm
    return out


def _config_record(quick, seed, cfg, plant, nominal, positions, guess, ident, model, i_gain, gains, best,
                   n_tune_tr, err_tune, kin, tr, timing, e_all, nu_all, arm_idx) -> dict:
    """The study's ``config`` entry: protocol, identified CC model and tuning, hybrid and LSTM, timings."""
    max_torque = float(nominal.max_torque)
    return {
        "quick": None if quick is None else bool(quick),
        "seed": int(seed),
        "plant": {"model": "SoftArm: planar PRB chain", "n_links": plant.n_links, "n_substeps": plant.n_substeps,
                  "period_s": cfg.period_s, "actuation_noise": float(nominal.actuation_noise),
                  "max_torque_Nm": max_torque},
        "nominal_arm": {"E_pa": 10e3, "nu": 0.5},
        "arms": [{"E_pa": float(e_all[a]), "nu": float(nu_all[a])} for a in arm_idx],
        "grid": {"E_pa": list(ARM_E_PA), "nu": list(ARM_NU)},
        "data": {"n_steps": cfg.n_data, "max_delta": cfg.data_max_delta, "action_range": list(cfg.data_action_range),
                 "angle_range_rad": [float(positions.min()), float(positions.max())]},
        "trajectory": {"n_steps": cfg.n_steps, "test": "1.1 (1 - cos 2 pi s) + 0.2 sin^2(3 pi s)",
                       "tuning": "0.9 (1 - cos 4 pi s) + 0.4 s", "s": "(t + 1) / n_steps"},
        "n_trials": cfg.n_trials,
        "cc": {
            "identified": model.as_dict(),
            "initial_guess": CCModel(*(float(v) for v in guess)).as_dict(),
            "identify_rmse_rad": ident.rmse_rad,
            "identify_initial_rmse_rad": ident.initial_rmse_rad,
            "identify_config": dataclasses.asdict(cfg.identify),
            "integral_gain": i_gain,
            "integral_gain_per_max_torque": float(gains[best]),
            "tuning_grid_per_max_torque": gains.tolist(),
            "tuning_trials": n_tune_tr,
            "tuning_error_pct": [float(e) for e in err_tune],
            "time_constant_s": model.damping / model.stiffness,
            "static_gain_rad_per_action": max_torque / model.stiffness,
        },
        "hybrid": {"w": cfg.w, "kinematics": {"solver": kin.solver, "pos_scale_rad": cfg.kin_pos_scale_rad,
                                               "pos_offset_rad": 0.0, "history": kin.history}},
        "lstm": {"config": cfg.lstm.to_dict(), "label": cfg.lstm.label, "test_error_pct": tr.test_error_pct,
                 "val_error_pct": tr.val_error_pct, "epochs_run": tr.epochs_run, "best_epoch": tr.best_epoch,
                 "max_epochs": cfg.max_epochs, "lr": cfg.train_lr},
        "timing_s": timing,
    }


def run_sim_study(
    quick: bool = False,
    seed: int = 0,
    out_dir: str | Path | None = None,
    *,
    progress: bool = False,
    config: SimStudyConfig | None = None,
) -> dict:
    """Run the simulation study (module docstring) and return its figures.

    The protocol in order, its numbered steps each a few lines or a named helper (``_tune_integral_gain``,
    ``_test_rows``, ``_diagnostics``, ``_figures``, ``_config_record``); longer than 80 lines because the
    steps hand each other the identified model, the trained LSTM and the chosen gain.

    Args:
        quick: the reduced smoke version (:meth:`SimStudyConfig.quick`), well under a minute.
        seed: PRNG seed of the data, training, and trials.
        out_dir: if given, ``sim_study.png`` (Fig. 11 style) is written there.
        progress: print one line per stage.
        config: overrides ``quick``.

    Returns:
        ``{"Hybrid": {"mean", "std"}, "CC": {...}, "LSTM": {...}`` (percent of 2.4 rad), ``"per_arm"``
        (list of ``{"E_pa", "nu", "stiffness_ratio_to_nominal", "Hybrid", "CC", "LSTM"}``),
        ``"diverged_runs"`` per controller (runs whose plant went non-finite, left out of the figures),
        ``"diagnostics"`` (see :class:`SimStudyConfig`; empty in the quick run), ``"paper"``,
        ``"definition"``, ``"config"`` (protocol, identified ``B, C, K``, chosen ``I``, the tuning grid's
        errors, LSTM training summary, timings) and ``"figure"`` (path or ``None``).
    """
    cfg = config if config is not None else (SimStudyConfig.quick() if quick else SimStudyConfig())
    t_start = time.perf_counter()
    timing: dict[str, float] = {}
    say = print if progress else (lambda *a, **k: None)

    def lap(name, t0):
        timing[name] = round(time.perf_counter() - t0, 2)
        say(f"[sim_study] {name}: {timing[name]:.1f} s")

    plant = SoftArm(period_s=cfg.period_s)
    nominal = arm_params(10e3, 0.5)
    max_torque = float(nominal.max_torque)
    _, _, k_tune, k_test = _study_keys(seed)

    # 1. data from the nominal arm
    t0 = time.perf_counter()
    positions, actions = nominal_arm_data(seed, cfg)
    lap("data", t0)

    # 2. CC identification
    t0 = time.perf_counter()
    guess = cc_model_from_arm(nominal)
    ident = identify_cc(positions, actions, max_torque=max_torque, period_s=cfg.period_s, init=guess, config=cfg.identify)
    model = ident.model
    lap("identify", t0)

    # 3. LSTM training
    t0 = time.perf_counter()
    tr = train_lstm(cfg.lstm, positions, actions, TrainConfig(lr=cfg.train_lr, max_epochs=cfg.max_epochs, seed=seed), progress=False)
    lap("train_lstm", t0)

    kin = KinematicsController(obs_dim=1, act_dim=1)
    kin_params = kin.default_params(pos_scale=cfg.kin_pos_scale_rad, pos_offset=[0.0])
    hybrid, hyb_params = make_hybrid(cfg.lstm, tr.params, kinematics=kin, kinematics_params=kin_params, w=cfg.w)
    runner = _Runner(plant, StudyController(CCController(), hybrid), hyb_params, cfg.chunk)

    # 4. tune the integral gain on the nominal arm, tuning trajectory
    t0 = time.perf_counter()
    gains, n_tune_tr, err_tune, best = _tune_integral_gain(cfg, runner, model, nominal, k_tune)
    i_gain = float(gains[best] * max_torque)
    lap("tune_cc", t0)

    # 5. the test on the arms (and, in the full run, diagnostics that explain it; never used to tune)
    t0 = time.perf_counter()
    grid, e_all, nu_all = arm_grid()
    arm_idx = np.asarray(cfg.arms, int)
    n_arms, n_tr, n_c = len(arm_idx), cfg.n_trials, len(CONTROLLERS)
    trial_keys = np.asarray(jax.random.split(k_test, n_arms * n_tr)).reshape(n_arms, n_tr, -1)
    rows, n_main, diag = _test_rows(cfg, nominal, i_gain, arm_idx, e_all, nu_all, trial_keys)
    n_rows = len(rows["arm"])
    a_rows = np.asarray(rows["arm"])
    arms_rows = _index(grid, a_rows)._replace(actuation_noise=jnp.asarray(rows["noise"], jnp.float32))
    cc_test = _stack_cc(cc_params(model, i_gain, max_torque, cfg.period_s), n_rows)._replace(
        integral_gain=jnp.asarray(np.asarray(rows["gain"]) * max_torque, jnp.float32))
    tg = evaluation_trajectory(cfg.n_steps)
    res = runner(arms_rows, cc_test, np.asarray(rows["use_cc"]), np.asarray(rows["w"]),
                 np.broadcast_to(tg, (n_rows,) + tg.shape), np.stack(rows["key"]))
    err_all = step_errors_pct(np.asarray(res.true_positions), tg[None])
    q = np.asarray(res.true_positions)[:n_main, :, 0].reshape(n_arms, n_tr, n_c, -1)
    err = err_all[:n_main].reshape(n_arms, n_tr, n_c, -1)
    diagnostics = _diagnostics(err_all, diag)
    lap("test", t0)

    out = _figures(err, grid, nominal, arm_idx, e_all, nu_all)
    out["paper"] = {k: {"mean": m, "std": s} for k, (m, s) in PAPER_SIM_STUDY.items()}
    out["definition"] = ARM_ERROR_DEFINITION
    out["diagnostics"] = diagnostics

    figure = None
    if out_dir is not None:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        figure = str(_plot(Path(out_dir) / "sim_study.png", tg, {n: q[:, :, CONTROLLERS.index(n)] for n in ("Hybrid", "CC")}, e_all[arm_idx], nu_all[arm_idx]))
    out["figure"] = figure
    timing["total"] = round(time.perf_counter() - t_start, 2)
    out["config"] = _config_record(quick if config is None else None, seed, cfg, plant, nominal, positions, guess,
                                   ident, model, i_gain, gains, best, n_tune_tr, err_tune, kin, tr, timing,
                                   e_all, nu_all, arm_idx)
    say(f"[sim_study] Hybrid {out['Hybrid']['mean']:.2f} +- {out['Hybrid']['std']:.2f} %, "
        f"CC {out['CC']['mean']:.2f} +- {out['CC']['std']:.2f} %, LSTM {out['LSTM']['mean']:.2f} +- "
        f"{out['LSTM']['std']:.2f} % (paper: hybrid 2.8 +- 3.4, CC 3.0 +- 3.9); total {timing['total']:.1f} s")
    return out
