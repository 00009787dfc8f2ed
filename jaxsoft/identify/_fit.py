"""Least squares of the four-chamber plant's physical parameters to a dataset, through the diffrax plant.

The dataset (``actions (T, 2)``, ``positions (T + 1, 2)``, ``positions[t + 1]`` at the end of period ``t``) is
split in time: the first ``1 - holdout`` (80 %) is fitted, the rest is held out. **Multiple shooting**: the
fitted part is cut into ``windows`` windows of ``window`` periods, evenly spaced; each window's state is warmed
up by running the plant from rest on the ``warmup`` actions before it (zeros before the data's start, where
the robot rests), then the plant's positions over the window, through the observation map, are compared with
the measured ones. Every window runs in one ``vmap`` inside one compiled program, and the solver is
optimistix's Levenberg-Marquardt on the residuals (mm) in the natural coordinates of ``_coords`` (log-scales
for positive parameters), its Jacobian by forward-mode autodiff through the ODE solves
(``FourChamberRobot(forward_mode=True)``).

At the optimum, the residual Jacobian ``J`` (residuals x fit coordinates) gives

* the **flat directions**: right singular vectors of the column-scaled Jacobian ``J D^-1`` (``D`` the columns'
  norms, so that one very sensitive coordinate does not make every other one look flat: the test is of
  collinearity, not of scale) whose singular value is below ``flat_rtol`` times the largest, and every
  coordinate whose column is numerically zero (it moves no residual; a small but real column gives a large
  standard deviation instead, flagged below); a coordinate
  whose squared loading on the flat directions exceeds ``flat_loading`` (0.1) is **not identifiable** from
  these data and is reported as such, not as a result;
* the **uncertainty** of the others: the Gauss-Newton covariance ``sigma^2 (J^T J)^+`` restricted to the
  non-flat directions (through the SVD, no inverse), ``sigma^2`` the residuals' variance per degree of freedom.
  A log-coordinate whose standard deviation exceeds 1 (a factor e) is reported as poorly determined.

The noise-free plant is fitted (actuation and tracker noise set to zero); the noise is what remains.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jax.flatten_util import ravel_pytree

from .._errors import ConfigError, DatasetError, ParameterError
from ..plants._pneumatic import (MODELS, PAPER_LAYOUT, ChamberLayout, FourChamberParams, FourChamberRobot,
                                 validate_params)
from ..plants._robots import _params
from ._coords import FIT_COORDS, LINE_NAMES, MEMORY_NAMES, ObservationMap, flat_names, from_fit, reported_value, to_fit



def default_layout(n_actions: int) -> ChamberLayout:
    """The chamber layout ``identify`` assumes for data of ``n_actions`` actuators when none is given: the
    paper's four chambers (one action per opposite pair) for 2, else ``n_actions`` chambers evenly spaced, one
    action each (a three-chamber arm at 0, 120 and 240 degrees). The observation map's rotation absorbs where
    chamber 0 points in the recording's frame."""
    return PAPER_LAYOUT if n_actions == 2 else ChamberLayout.evenly(int(n_actions), "each")


@dataclasses.dataclass(frozen=True)
class FitConfig:
    """Sizes of the fit.

    Attributes:
        windows: number of shooting windows in the fitted part.
        window: periods per window whose positions are compared.
        warmup: periods of actions before each window run from rest to warm its state up.
        max_steps: Levenberg-Marquardt iterations at most.
        holdout: held-out fraction at the end of the data.
        rtol: relative tolerance of the solver (on the parameters and the loss).
        flat_rtol: a singular value of the Jacobian below ``flat_rtol`` times the largest is a flat direction.
        flat_loading: a coordinate whose squared loading on the flat directions exceeds this is not identifiable.
        fit_scale: fit the observation map's scale too. Off by default: positions in mm are mm, and with the
            body length held fixed the scale is nearly degenerate with the gains over the stiffness (the tip
            moves ``scale L gain p / k``), which only the stiffening's curvature tells apart.
        k_step: horizon of the k-step prediction error (periods).
        start_valve_scales: starting points of the fit, as factors on the base robot's valve conductance (how
            fast the orifices fill the chambers, which a recording only weakly tells apart from a faster body
            or a shorter delay): with more than one, the solver runs ``screen_steps`` steps from each (all in
            one vmapped program) and goes on from the one whose loss is lowest. Models without valves start
            once.
        screen_steps: solver steps from each starting point before the best one is chosen (fewer than
            ``max_steps``; the rest continue from the chosen one).
    """

    windows: int = 40
    window: int = 25
    warmup: int = 40
    max_steps: int = 30
    holdout: float = 0.2
    rtol: float = 1e-4
    flat_rtol: float = 1e-3
    flat_loading: float = 0.1
    k_step: int = 5
    fit_scale: bool = False
    start_valve_scales: tuple = (1.0,)
    screen_steps: int = 8


#: The full fit (``jaxsoft identify``) and the quick one (``--quick``, tests).
FULL = FitConfig()
QUICK = FitConfig(windows=16, window=15, warmup=20, max_steps=20)


def fit_names(model: str) -> tuple[str, ...]:
    """The fit coordinates of a plant model: the line model fits everything in ``FIT_COORDS`` but the chambers'
    time constants; the memory model the same less the line model's own (``LINE_NAMES``); the quasi-static one
    has no memory, valves or volumes, and fits the chambers' time constants instead."""
    if model == "line":
        return tuple(n for n in FIT_COORDS if n != "chamber_tau_s")
    if model == "memory":
        return tuple(n for n in FIT_COORDS if n != "chamber_tau_s" and n not in LINE_NAMES)
    return tuple(n for n in FIT_COORDS if n not in MEMORY_NAMES and n not in LINE_NAMES
                 and n not in ("chamber_volume_ml", "valve_conductance"))


def check_data(positions, actions, period_s: float, model: str, config: FitConfig,
               layout: ChamberLayout | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Checked float64 copies of the data; raise a specific error for what the fit cannot take.

    Raises:
        DatasetError: shapes, non-finite values, actions outside [-1, 1], too few samples, or a number of
            actuators other than the chamber layout's actions.
        ConfigError: a bad period, model or configuration.
    """
    if model not in MODELS:
        raise ConfigError(f"model must be one of {', '.join(repr(m) for m in MODELS)}, got {model!r}")
    if not (isinstance(period_s, (int, float, np.floating)) and np.isfinite(period_s) and period_s > 0):
        raise ConfigError(f"period_s must be a positive number of seconds, got {period_s!r}")
    if not 0.0 < config.holdout < 1.0:
        raise ConfigError(f"holdout must lie in (0, 1), got {config.holdout}")
    a = np.asarray(actions, np.float64)
    p = np.asarray(positions, np.float64)
    if a.ndim != 2 or p.ndim != 2 or p.shape[0] != a.shape[0] + 1:
        raise DatasetError(f"need actions (T, m) and positions (T + 1, d), got {a.shape} and {p.shape}")
    if layout is not None and a.shape[1] != layout.n_actions:
        raise DatasetError(
            f"the data has {a.shape[1]} actuators, but the chamber layout ({layout.describe()}) takes "
            f"{layout.n_actions} actions; give the robot's own layout (--chambers, --chamber-rule)")
    if p.shape[1] != 2:
        raise DatasetError(f"the plant observes 2D tip positions; the data has {p.shape[1]} position coordinates")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(p))):
        bad = "actions" if not np.all(np.isfinite(a)) else "positions"
        row = int(np.argwhere(~np.isfinite(a if bad == "actions" else p))[0, 0])
        raise DatasetError(f"{bad} hold a non-finite value at row {row}; cut the recording into valid segments")
    if np.any(np.abs(a) > 1.0 + 1e-6):
        raise DatasetError(f"actions must lie in [-1, 1] (jaxsoft's dataset convention), got a range "
                           f"[{a.min():.3g}, {a.max():.3g}]")
    n_train = round(a.shape[0] * (1.0 - config.holdout))
    need = config.window + 1
    if n_train < 2 * config.window or a.shape[0] - n_train < config.k_step + 1:
        raise DatasetError(f"too few samples to identify: {a.shape[0]} ({n_train} fitted, "
                           f"{a.shape[0] - n_train} held out); need at least {2 * config.window} fitted and "
                           f"{config.k_step + 1} held out (windows of {need - 1} periods)")
    return a, p


def window_starts(n_train: int, config: FitConfig) -> np.ndarray:
    """Start periods of the shooting windows: ``config.windows`` evenly spaced starts (fewer when the fitted
    part is short), each window inside the first ``n_train`` periods."""
    last = n_train - config.window
    count = min(config.windows, last + 1)
    return np.unique(np.linspace(0, last, count).round().astype(int))


def shooting_windows(actions: np.ndarray, positions: np.ndarray, starts: np.ndarray, warmup: int, window: int):
    """``(acts (n, warmup + window, 2), targets (n, window, 2))``: each window's warm-up and window actions
    (zeros before the data's start) and its measured positions."""
    padded = np.concatenate([np.zeros((warmup, actions.shape[1])), actions])
    acts = np.stack([padded[s:s + warmup + window] for s in starts])
    targets = np.stack([positions[s + 1:s + window + 1] for s in starts])
    return acts, targets


def simulate(plant: FourChamberRobot, params: FourChamberParams, actions: jax.Array) -> jax.Array:
    """Noise-free tip positions ``(T, 2)`` (mm, plant frame) at the end of each period, from rest."""
    quiet = params._replace(actuation_noise_bar=jnp.zeros_like(params.actuation_noise_bar))
    key = jax.random.PRNGKey(0)  # unused by the noise-free plant's draws (zero noise)

    def body(state, action):
        state, _ = plant.step(quiet, state, action, key)
        return state, plant.position(quiet, state)

    return jax.lax.scan(body, plant.init(quiet), actions)[1]


def _residuals(z, args, *, plant, warmup):
    base, acts, targets = args
    params, obs = from_fit(z, base)
    pos = jax.vmap(simulate, in_axes=(None, None, 0))(plant, params, acts)[:, warmup:]
    r = (obs.apply(pos) - targets).reshape(-1)
    return jnp.where(jnp.isfinite(r), r, 1e3)  # a diverged trial step is a large residual, rejected by LM


@dataclasses.dataclass(frozen=True)
class FitResult:
    """The raw result of :func:`fit_plant` (``identify`` builds its report from it).

    Attributes:
        params: the fitted robot (``FourChamberParams``).
        observation_map: the fitted :class:`ObservationMap`.
        z: the fit coordinates at the optimum ``{name: array}``.
        labels: one label per scalar fit coordinate (ravel order).
        jacobian: ``(residuals, coordinates)`` at the optimum.
        residuals: ``(residuals,)`` at the optimum (mm).
        steps: solver iterations; ``converged``: whether it met its tolerance.
    """

    params: FourChamberParams
    observation_map: ObservationMap
    z: dict
    labels: list
    jacobian: np.ndarray
    residuals: np.ndarray
    steps: int
    converged: bool
    starts: tuple = ()


def initial_guess(plant, base, actions, positions, n_train, simulate_fn, fit_scale: bool = False) -> ObservationMap:
    """The observation map that best maps the base robot's free run onto the fitted part of the data (a
    least-squares similarity transform, Umeyama's, with the scale held at 1 unless ``fit_scale``; reflections
    are not allowed)."""
    x = np.asarray(simulate_fn(base, jnp.asarray(actions[:n_train], jnp.float32)), np.float64)
    y = positions[1:n_train + 1]
    mx, my = x.mean(0), y.mean(0)
    xc, yc = x - mx, y - my
    u, s, vt = np.linalg.svd(yc.T @ xc / len(x))
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    rot = u @ np.diag([1.0, d]) @ vt
    var = float(np.mean(np.sum(xc ** 2, axis=1)))
    scale = float((s[0] + d * s[1]) / var) if var > 1e-12 else 1.0
    scale = scale if (scale > 0 and fit_scale) else 1.0
    angle = float(np.arctan2(rot[1, 0], rot[0, 0]))
    offset = my - scale * mx @ rot.T
    f32 = lambda v: jnp.asarray(v, jnp.float32)
    return ObservationMap(offset_mm=f32(offset), rotation_rad=f32(angle), scale=f32(scale))


def fit_plant(actions: np.ndarray, positions: np.ndarray, *, period_s: float, model: str = "memory",
              config: FitConfig = FULL, base: FourChamberParams | None = None,
              layout: ChamberLayout | None = None,
              log: Callable[[str], None] = lambda s: None) -> tuple[FitResult, Callable]:
    """Fit the plant to checked data (:func:`check_data`); return the :class:`FitResult` and the compiled
    free-run simulator ``(params, actions) -> positions`` (plant frame), reused for the evaluation."""
    _check_starts(config)
    layout = default_layout(actions.shape[1]) if layout is None else layout
    base = (_params(n_chambers=layout.n_chambers) if base is None
            else jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float32), base))
    plant = FourChamberRobot(period_s=float(period_s), model=model, forward_mode=True, layout=layout)
    plant.check_chambers(base)
    n_train = round(actions.shape[0] * (1.0 - config.holdout))
    sim = jax.jit(lambda p, a: simulate(plant, p, a))
    log(f"initial observation map from the base robot's free run on {n_train} fitted periods")
    obs0 = initial_guess(plant, base, actions, positions, n_train, sim, config.fit_scale)
    names = tuple(n for n in fit_names(model) if n != "scale" or config.fit_scale)
    z0 = {n: v for n, v in to_fit(base, obs0).items() if n in names}
    starts = window_starts(n_train, config)
    acts, targets = shooting_windows(actions, positions, starts, config.warmup, config.window)
    args = (base, jnp.asarray(acts, jnp.float32), jnp.asarray(targets, jnp.float32))
    resid = lambda z, a: _residuals(z, a, plant=plant, warmup=config.warmup)  # noqa: E731

    def solver_of(max_steps: int):
        def solve(z0, args):
            solver = optx.LevenbergMarquardt(rtol=config.rtol, atol=1e-6)
            sol = optx.least_squares(resid, solver, z0, args, max_steps=max_steps, throw=False,
                                     options={"jac": "fwd"})
            return sol.value, sol.stats["num_steps"], sol.result == optx.RESULTS.successful
        return solve

    log(f"Levenberg-Marquardt on {len(starts)} windows of {config.window} periods (warm-up {config.warmup}), "
        f"{sum(int(np.prod(np.shape(v))) for v in z0.values())} coordinates, at most {config.max_steps} steps "
        "(compiling, then solving)")
    z0, spent, tried = _screen_starts(z0, args, resid, solver_of, config, log)
    z, steps, ok = jax.jit(solver_of(config.max_steps - spent))(z0, args)
    steps = int(steps) + spent
    log(f"solver: {int(steps)} steps, {'converged' if bool(ok) else 'stopped at the step limit'}; "
        "Jacobian at the optimum")
    params, obs = from_fit(z, base)
    try:
        validate_params(params)
    except ParameterError as exc:
        raise DatasetError(f"the fit left the plant's physical range after {int(steps)} steps ({exc}): the plant "
                           f"({plant.layout.describe()}, model {model!r}) does not reach these data from the base "
                           "robot; check the chamber layout (--chambers, --chamber-rule), the units and the "
                           "alignment of the recording") from None
    flat0, unravel = ravel_pytree(z)
    jac = jax.jit(jax.jacfwd(lambda v: resid(unravel(v), args)))(flat0)
    r = jax.jit(resid)(z, args)
    return FitResult(params=params, observation_map=obs, z=jax.tree_util.tree_map(np.asarray, z),
                     labels=flat_names(z), jacobian=np.asarray(jac, np.float64), residuals=np.asarray(r, np.float64),
                     steps=int(steps), converged=bool(ok), starts=tried), sim


def _check_starts(config: FitConfig) -> None:
    scales = tuple(config.start_valve_scales)
    if not scales or any(not (isinstance(x, (int, float, np.floating)) and np.isfinite(x) and x > 0) for x in scales):
        raise ConfigError(f"start_valve_scales must be positive factors, got {config.start_valve_scales!r}")
    if len(scales) > 1 and not 0 < int(config.screen_steps) < int(config.max_steps):
        raise ConfigError(f"screen_steps must lie in 1 .. max_steps - 1 ({config.max_steps - 1}), "
                          f"got {config.screen_steps}")


def _screen_starts(z0: dict, args, resid, solver_of, config: FitConfig, log) -> tuple[dict, int, tuple]:
    """``(z, steps spent, starts)``: with several ``config.start_valve_scales`` (and a fitted valve
    conductance), ``screen_steps`` solver steps from each starting point in one vmapped program, and the
    end point whose loss (sum of squared residuals) is lowest; ``starts`` lists each start's factor and loss.
    Otherwise ``z0`` itself, no step spent."""
    scales = tuple(float(x) for x in config.start_valve_scales)
    if len(scales) == 1 and scales[0] == 1.0 or "valve_conductance" not in z0:
        return z0, 0, ()
    shift = jnp.log(jnp.asarray(scales, jnp.float32))
    z0s = {k: (jnp.stack([v + d for d in shift]) if k == "valve_conductance"
               else jnp.broadcast_to(v, (len(scales),) + jnp.shape(v))) for k, v in z0.items()}
    screen = jax.jit(jax.vmap(solver_of(int(config.screen_steps)), in_axes=(0, None)))
    zs, _, _ = screen(z0s, args)
    losses = np.asarray(jax.jit(jax.vmap(lambda z: jnp.sum(resid(z, args) ** 2)))(zs), np.float64)
    best = int(np.argmin(np.where(np.isfinite(losses), losses, np.inf)))
    tried = tuple({"valve_scale": x, "loss_mm2": float(v), "chosen": i == best}
                  for i, (x, v) in enumerate(zip(scales, losses)))
    log(f"{len(scales)} starts (valve conductance x " + ", ".join(f"{x:g}" for x in scales) + f"), {config.screen_steps} "
        "steps each: losses " + ", ".join(f"{v:.4g}" for v in losses) + f" mm^2; going on from x {scales[best]:g}")
    return {k: v[best] for k, v in zs.items()}, int(config.screen_steps), tried


def uncertainty(fit: FitResult, flat_rtol: float, flat_loading: float = 0.1) -> dict:
    """Flat directions and per-coordinate uncertainty at the optimum (module docstring).

    Returns:
        ``sigma_mm`` (residual std per coordinate of a position), ``covariance_z`` (the restricted
        Gauss-Newton covariance of the fit coordinates, in ``labels`` order), ``singular_values`` (relative to the
        largest), ``flat_directions`` (each: relative singular value and the coordinates loading on it), and
        ``coordinates``: per label the fit coordinate ``z``, its std ``sd_z`` (null where not identifiable),
        the flat loading, and ``identifiable``.
    """
    J, r = fit.jacobian, fit.residuals
    n, m = J.shape
    dof = max(n - m, 1)
    sigma2 = float(r @ r) / dof
    if not np.all(np.isfinite(J)):
        raise DatasetError("the residual Jacobian at the optimum is not finite; the fit diverged")
    norms = np.linalg.norm(J, axis=0)
    dead = norms <= 1e-9 * (float(norms.max()) if norms.size and norms.max() > 0 else 1.0)  # numerically zero
    scale = np.where(dead, 1.0, norms)
    Js = np.where(dead[None, :], 0.0, J / scale)  # columns of norm 1, a coordinate that moves nothing zero
    _, s, vt = np.linalg.svd(Js, full_matrices=False)
    smax = float(s[0]) if s.size and s[0] > 0 else 1.0
    rel = s / smax
    flat = rel < flat_rtol
    # a flat direction of the scaled coordinates is D^-1 v in the fit coordinates: the loadings are the diagonal of
    # the projector onto those directions there (orthonormalised), so a coordinate's share of a flat direction
    # does not depend on how sensitive the residuals are to it
    flat_z = vt[flat].T / scale[:, None]
    q = np.linalg.qr(flat_z)[0] if flat.any() else np.zeros((m, 0))
    loading = np.where(dead, 1.0, np.sum(q ** 2, axis=1))
    keep = ~flat
    # the Gauss-Newton covariance of the scaled coordinates, back to the fit coordinates: D^-1 C D^-1
    cov_s = (vt[keep].T / s[keep] ** 2) @ vt[keep] * sigma2 if keep.any() else np.zeros((m, m))
    cov = cov_s / scale[:, None] / scale[None, :]
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    zflat = np.concatenate([np.ravel(fit.z[k]) for k in sorted(fit.z)])
    coords = {}
    for j, label in enumerate(fit.labels):
        name = label.split("[")[0]
        log_like = FIT_COORDS[name][1] not in ("raw", "tanh")
        on_flat = loading[j] > flat_loading
        ident = bool(not on_flat and (not log_like or sd[j] <= 1.0))
        reason = None if ident else ("flat direction of the loss" if on_flat else "std of its log above 1")
        coords[label] = {"z": float(zflat[j]), "sd_z": None if on_flat else float(sd[j]),
                         "flat_loading": float(loading[j]), "identifiable": ident, "reason": reason}
    directions = []
    for i in np.flatnonzero(flat):
        v = vt[i] / scale
        v = v / np.linalg.norm(v)  # the direction in the fit coordinates
        top = np.argsort(-np.abs(v))[:4]
        directions.append({"relative_singular_value": float(rel[i]),
                           "loadings": {fit.labels[j]: float(v[j]) for j in top if abs(v[j]) > 0.1}})
    return {"sigma_mm": float(np.sqrt(sigma2)), "n_residuals": int(n), "n_coordinates": int(m),
            "covariance_z": cov.tolist(), "labels": list(fit.labels),
            "singular_values": rel.tolist(), "flat_rtol": float(flat_rtol), "flat_directions": directions,
            "coordinates": coords}


def parameter_table(fit: FitResult, unc: dict) -> dict:
    """Per fitted scalar: ``value`` (natural units; ``relaxing`` as ``1 / relaxed_ratio - 1``), ``sd`` (same
    units, delta method; null where not identifiable), the fit coordinate ``z`` and its std ``sd_z``,
    ``relative_sd`` (log-coordinates), the ``coordinate`` kind, ``identifiable`` and ``reason``."""
    table = {}
    for label, c in unc["coordinates"].items():
        name = label.split("[")[0]
        coord = FIT_COORDS[name][1]
        value = float(reported_value(name, np.float64(c["z"])))
        sd = c["sd_z"]
        if sd is not None:
            if coord in ("log", "log_relaxing"):
                sd_nat = value * sd
            elif coord == "logit":
                sd_nat = value * (1 - value) * sd
            elif coord == "tanh":
                sd_nat = (1 - value ** 2) * sd
            else:
                sd_nat = sd
        else:
            sd_nat = None
        table[label] = {"value": value, "sd": sd_nat, "z": c["z"], "sd_z": sd,
                        "relative_sd": sd if coord in ("log", "log_relaxing") else None, "coordinate": coord,
                        "identifiable": c["identifiable"], "reason": c["reason"]}
    return table


def static_gains(unc: dict) -> dict:
    """The quasi-static bend per bar of each chamber, ``chamber_gain[i] / bend_stiffness`` (rad / bar): what a
    slow response informs even where gains and stiffness are only known together. Per chamber ``value``,
    ``relative_sd`` (from the covariance of the two log-coordinates; null where either is not identifiable)."""
    labels = unc["labels"]
    if "bend_stiffness" not in labels:
        return {}
    cov = np.asarray(unc["covariance_z"])
    coords = unc["coordinates"]
    k = labels.index("bend_stiffness")
    out = {}
    for i in range(sum(label.startswith("chamber_gain[") for label in labels)):
        g = labels.index(f"chamber_gain[{i}]")
        z = coords[labels[g]]["z"] - coords["bend_stiffness"]["z"]
        ok = coords[labels[g]]["sd_z"] is not None and coords["bend_stiffness"]["sd_z"] is not None
        var = cov[g, g] + cov[k, k] - 2 * cov[g, k]
        out[f"chamber_gain[{i}]/bend_stiffness"] = {"value": float(np.exp(z)), "z": float(z),
                                                    "relative_sd": float(np.sqrt(max(var, 0.0))) if ok else None}
    return out
