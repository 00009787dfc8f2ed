"""Sweep configuration: value parsing, :class:`SweepConfig` (its hash names a results folder's content),
the sweep's errors."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os

import numpy as np

from ..._errors import ConfigError, JaxsoftError
from ..._values import parse_values as parse_values
from ...controllers._registry import controller_entry, controller_names, parse_w, valid_w
from ...plants._registry import PopulationSpec, plant_entry, plant_names
from ...plants._robot_file import is_robot_file

MANIFEST_FORMAT = "jaxsoft-sweep"
_MANIFEST_VERSION = 1


def sweep_controllers() -> tuple[str, ...]:
    """The registry's controllers a sweep runs: every one but the adaptive hybrid (it has no fixed w)."""
    return tuple(n for n in controller_names() if n != "adaptive")


#: The sweepable controllers registered when the package was imported (``sweep_controllers()`` also sees
#: controllers registered later).
CONTROLLERS = sweep_controllers()
#: Controllers without the offline network (w = 1 only).
ONLINE_ONLY = tuple(n for n in CONTROLLERS if controller_entry(n).online_only)
#: Plants the CC baseline is built for (the four-chamber robot, either model).
CC_PLANTS = ("four_chamber", "four_chamber_quasi_static")
SOLVERS = ("iterative", "ridge")
STATS = ("error_mean_pct", "error_std_pct", "error_max_pct")
DEFAULT_RUNS_PER_CALL = 2048


class SweepError(JaxsoftError):
    """A sweep cannot start or go on (a results folder from another sweep, a corrupt chunk)."""


class SweepDiskError(SweepError, OSError):
    """Writing a chunk failed (full disk, no permission); the chunks finished before stay intact."""


# --- parsing ------------------------------------------------------------------------------------------

def parse_weights(text: str) -> tuple[float, ...]:
    """``--w``: values of ``w`` in ``[0, 1]`` (``0:1:21``, ``0,0.1,0.5`` or ``0.1``); :func:`jaxsoft.parse_w`."""
    return parse_w(text)


# --- configuration ------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """Everything that determines a sweep's numbers (its hash names a results folder's content).

    Attributes:
        plant: ``"four_chamber"`` or ``"arm"``.
        period_s: control period (s); default 0.3 s for the four-chamber robot, 1 s for the arm.
        controller: ``"hybrid"`` (LSTM + K, swept over ``weights``), ``"hybrid-jacobian"`` / ``"hybrid-arx"``
            (the Broyden Jacobian or the RLS ARX model in place of K), ``"lstm"`` (w = 0; a GRU checkpoint
            gives the GRU), or an online controller alone (w = 1): ``"kinematics"``, ``"jacobian"``, ``"arx"``;
            or ``"cc"``, the four-chamber CC baseline (w = 1 in the table: no network), identified on alpha0's
            random-actuation run collected in the sweep's plant at its period with ``PRNGKey(seed)``
            (``cc_samples`` samples, ``cc_steps`` Adam steps; ``jaxsoft.studies._controllers_study.identify_cc``,
            as ``jaxsoft controllers`` does). The LSTM weights are not used.
        weights: values of ``w``.
        solver: the kinematics solver, ``"iterative"`` (paper-faithful Adam steps) or ``"ridge"``.
        robots: named robots (``alpha0`` ... ``beta3``), four-chamber only.
        variants: number of beta-like variants drawn from ``variant_seed`` (four-chamber), or of arms
            drawn uniformly from the ``arm_e_pa`` x ``arm_nu`` box (arm, with ``arm_sampling="uniform"``).
        variant_seed: the sampler's seed (an int >= 0).
        spread: the sampler's relative spread (``None``: the mold's, 0.35).
        arm_e_pa: for the arm, the grid values (``arm_sampling="grid"``) or the ``(low, high)`` range
            (``"uniform"``) of Young's modulus (Pa).
        arm_nu: for the arm, the grid values or the ``(low, high)`` range of Poisson's ratio.
        arm_sampling: ``"grid"`` (every pair, E-major) or ``"uniform"``.
        trajectories: trajectory names (``A``, ``B`` for the four-chamber robot; ``arm`` for the arm).
        n_targets: targets per trajectory (control ticks per run).
        trials: runs per (variant, w, trajectory), each with its own noise.
        seed: seed of the plant noise.
        lstm: where the LSTM weights come from: ``{"checkpoint": path, "sha256": digest}`` or
            ``{"random_init": "layers-window-hidden", "seed": s}`` (throughput tests only).
        chunk_variants: variants per chunk on disk.
        memory_scales: memory strengths ``m`` (``jaxsoft.scale_memory``: 0 = no creep or hysteresis, 1 = the
            robots themselves, 2 = twice) applied to every robot of the four-chamber population, each a
            population of its own (``m=0.5``, ...); empty: the robots as they are.
        cc_samples: samples of alpha0 in the CC's identification run (``controller="cc"`` only).
        cc_steps: Adam steps of the CC's identification (``controller="cc"`` only).
    """

    plant: str = "four_chamber"
    period_s: float = 0.3
    controller: str = "hybrid"
    weights: tuple[float, ...] = (0.1,)
    solver: str = "iterative"
    robots: tuple[str, ...] = ()
    variants: int = 0
    variant_seed: int = 0
    spread: float | None = None
    arm_e_pa: tuple[float, ...] = ()
    arm_nu: tuple[float, ...] = ()
    arm_sampling: str = "grid"
    trajectories: tuple[str, ...] = ("A", "B")
    n_targets: int = 400
    trials: int = 3
    seed: int = 0
    lstm: dict = dataclasses.field(default_factory=lambda: {"random_init": "4-10-128", "seed": 0})
    chunk_variants: int = 256
    memory_scales: tuple[float, ...] = ()
    cc_samples: int = 2000
    cc_steps: int = 1500

    def __post_init__(self):
        def err(field, allowed, value):
            raise ConfigError(f"sweep config field '{field}' must be {allowed}, got {value!r}")

        if self.plant not in plant_names() and not is_robot_file(self.plant):
            err("plant", f"one of {plant_names()} or a robot file (a path ending in .json)", self.plant)
        sweepable = sweep_controllers()
        if self.controller not in sweepable:
            err("controller", f"one of {sweepable}", self.controller)
        if self.solver not in SOLVERS:
            err("solver", f"one of {SOLVERS}", self.solver)
        if not (isinstance(self.period_s, (int, float)) and np.isfinite(self.period_s) and self.period_s > 0):
            err("period_s", "a positive number of seconds", self.period_s)
        if not valid_w(self.weights):
            err("weights", "a non-empty list of distinct values in [0, 1]", self.weights)
        if self.controller == "lstm" and tuple(self.weights) != (0.0,):
            err("weights", "(0.0,) for controller 'lstm' (the LSTM alone is w = 0)", self.weights)
        if self.controller in sweepable and controller_entry(self.controller).online_only \
                and tuple(self.weights) != (1.0,):
            err("weights", f"(1.0,) for controller '{self.controller}' (w = 1)", self.weights)
        for name in ("variants", "variant_seed", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                err(name, "an integer >= 0", v)
        for name in ("n_targets", "trials", "chunk_variants", "cc_samples", "cc_steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                err(name, "an integer >= 1", v)
        if self.n_targets < 2:
            err("n_targets", "an integer >= 2", self.n_targets)
        if not self.trajectories:
            err("trajectories", "a non-empty list of trajectory names", self.trajectories)
        if self.arm_sampling not in ("grid", "uniform"):
            err("arm_sampling", "'grid' or 'uniform'", self.arm_sampling)
        scales = np.asarray(self.memory_scales, float)
        if scales.size and (scales.ndim != 1 or not np.all(np.isfinite(scales)) or np.any(scales < 0)
                            or len(set(scales.tolist())) != scales.size):
            err("memory_scales", "distinct finite values >= 0", self.memory_scales)
        if self.controller == "cc":
            if self.plant not in CC_PLANTS:
                err("plant", f"one of {CC_PLANTS} for controller 'cc' (the four-chamber CC baseline)", self.plant)
            if self.cc_samples < 200:
                err("cc_samples", "an integer >= 200 (the CC's identification run)", self.cc_samples)
        plant_entry(self.plant).check_config(PopulationSpec.of(self))
        if not isinstance(self.lstm, dict) or not ({"checkpoint", "sha256"} <= set(self.lstm)
                                                   or {"random_init", "seed"} <= set(self.lstm)):
            err("lstm", "{'checkpoint': path, 'sha256': digest} or {'random_init': 'L-W-H', 'seed': s}", self.lstm)
        if "random_init" in self.lstm:
            from ...controllers._lstm import LSTMConfig

            LSTMConfig.from_label(self.lstm["random_init"])  # a bad label is refused here, naming it

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = list(v)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> SweepConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ConfigError(f"unknown sweep config fields {sorted(unknown)}; allowed: {sorted(names)}")
        kw = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
        return cls(**kw)

    def hashed_dict(self) -> dict:
        """The fields the hash covers: every field, the checkpoint by content (sha256) not by path."""
        d = self.to_dict()
        if is_robot_file(d["plant"]):  # a robot file by content: an edited or re-identified twin is a new sweep
            d["plant"] = {"robot_file_sha256": file_sha256(d["plant"])}
        if not d["memory_scales"]:
            del d["memory_scales"]  # so a sweep folder written before this field existed still resumes
        if d["controller"] == "cc":
            del d["lstm"]  # the CC uses no network
        else:
            del d["cc_samples"], d["cc_steps"]  # as memory_scales: only the CC's sweeps depend on them
            if "checkpoint" in d["lstm"]:
                d["lstm"] = {"sha256": d["lstm"]["sha256"]}
        return d

    @property
    def config_hash(self) -> str:
        text = json.dumps(self.hashed_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def config_differences(on_disk: dict, requested: dict) -> list[str]:
    """Human-readable ``field: on disk X, requested Y`` for every differing field."""
    out = []
    for k in sorted(set(on_disk) | set(requested)):
        a, b = on_disk.get(k, "<absent>"), requested.get(k, "<absent>")
        if a != b:
            out.append(f"{k}: on disk {a!r}, requested {b!r}")
    return out


def file_sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
