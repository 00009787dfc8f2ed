"""The plant registry: every simulated plant a study can run, by name (brax's ``envs`` registry style).

A plant entry says how to build the static plant for a control period, which population of robots a
study's configuration names, which tracking targets it has, and the size of its working space (the scale
of the percentage error). A study (the sweep, for instance) looks its plant up here and never branches on
a plant's name. A new plant is one module plus one :func:`register_plant` line in
:mod:`jaxsoft.plants._catalogue`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from .._errors import ConfigError

__all__ = ["PlantEntry", "Population", "plant_entry", "plant_names", "register_plant"]


@dataclasses.dataclass(frozen=True)
class Population:
    """Robots of a study: a parameter pytree with a leading axis and one name / group label each."""

    params: Any
    names: tuple[str, ...]
    groups: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.names)


@dataclasses.dataclass(frozen=True)
class PopulationSpec:
    """Which robots of a plant a study runs: what a plant entry's ``population`` and ``check_config`` read.

    Attributes:
        robots: named robots (``alpha0`` ... ``beta3``; four-chamber plants only).
        variants: number of robots drawn around the mold (four-chamber), or of arms drawn from the
            E x nu box.
        variant_seed: the sampler's seed (an int).
        spread: the sampler's relative spread (``None``: the mold's, ``MOLD_SPREAD``).
        memory_scales: memory strengths applied to every robot (``jaxsoft.scale_memory``); empty: as they
            are.
        arm_e_pa: the arm's Young's moduli (Pa): grid values, or a ``(low, high)`` range with
            ``arm_sampling="uniform"``.
        arm_nu: the arm's Poisson ratios: grid values, or a ``(low, high)`` range with
            ``arm_sampling="uniform"``.
        arm_sampling: ``"grid"`` (every pair, E-major) or ``"uniform"``.
    """

    robots: tuple[str, ...] = ()
    variants: int = 0
    variant_seed: int = 0
    spread: float | None = None
    memory_scales: tuple[float, ...] = ()
    arm_e_pa: tuple = ()
    arm_nu: tuple = ()
    arm_sampling: str = "grid"

    @classmethod
    def of(cls, config: Any) -> PopulationSpec:
        """The population fields of a study configuration that has them (the fields it lacks keep their
        defaults), so a study hands the plant layer this small type instead of its whole configuration."""
        names = [f.name for f in dataclasses.fields(cls)]
        return cls(**{n: getattr(config, n) for n in names if hasattr(config, n)})


@dataclasses.dataclass(frozen=True)
class PlantEntry:
    """How a study uses one plant.

    Attributes:
        name: registry name (``"four_chamber"``, ``"arm"``, ...).
        description: one line for ``--help`` and error messages.
        make: ``make(period_s) -> plant`` (a static, hashable plant object).
        default_period_s: the control period its studies use unless told otherwise (s).
        obs_dim: observation size (``2`` for the four-chamber robot's tip position in mm, ``1`` for the
            arm's bending angle in rad).
        act_dim: action size (actions in [-1, 1]).
        workspace: working-space size (observation units) the percentage error divides by.
        position_scale: the kinematics controller's default position scale (observation units).
        trajectories: names of its tracking targets.
        targets: ``targets(name, n_targets) -> (n_targets, obs_dim)`` array.
        population: ``population(spec: PopulationSpec) -> Population``.
        check_config: ``check_config(spec: PopulationSpec)`` raises ``ConfigError`` for population fields
            that do not fit this plant.
    """

    name: str
    description: str
    make: Callable[[float], Any]
    default_period_s: float
    obs_dim: int
    act_dim: int
    workspace: float
    position_scale: float
    trajectories: tuple[str, ...]
    targets: Callable[[str, int], np.ndarray]
    population: Callable[[PopulationSpec], Population]
    check_config: Callable[[PopulationSpec], None] = lambda spec: None

    def target_array(self, names, n_targets: int) -> np.ndarray:
        """``(len(names), n_targets, obs_dim)`` float32 targets; raises ``ConfigError`` for unknown names."""
        bad = [n for n in names if n not in self.trajectories]
        if bad:
            raise ConfigError(
                f"unknown trajectories {bad} for plant '{self.name}'; it has: {', '.join(self.trajectories)}"
            )
        return np.stack([np.asarray(self.targets(n, int(n_targets)), np.float32) for n in names])


_REGISTRY: dict[str, PlantEntry] = {}
_FILE_ENTRY: list[Callable[[str], PlantEntry]] = []  # robot file -> its entry (set by _catalogue)


def register_file_plants(factory: Callable[[str], PlantEntry]) -> None:
    """Make :func:`plant_entry` answer a path ending in ``.json`` with ``factory(path)`` (the catalogue's
    robot-file entry), so that the registry need not import the plants it lists."""
    _FILE_ENTRY[:] = [factory]


def register_plant(entry: PlantEntry) -> PlantEntry:
    """Add ``entry`` to the registry, so that studies (``jaxsoft sweep --plant NAME``, ...) and
    :func:`plant_entry` find it by its name.

    Args:
        entry: the plant's ``PlantEntry``; its ``name`` must not be registered yet.

    Returns:
        ``entry`` itself (so a module can keep it: ``ENTRY = register_plant(PlantEntry(...))``).

    Raises:
        ValueError: a plant named ``entry.name`` is registered already.

    Examples:
        >>> import dataclasses, jaxsoft
        >>> arm = jaxsoft.plant_entry("arm")
        >>> slow = dataclasses.replace(arm, name="slow_arm", description="the arm at 2 s",
        ...                            default_period_s=2.0)
        >>> jaxsoft.register_plant(slow) is slow
        True
        >>> "slow_arm" in jaxsoft.plant_names()
        True
    """
    if entry.name in _REGISTRY:
        raise ValueError(f"a plant named {entry.name!r} is registered already")
    _REGISTRY[entry.name] = entry
    return entry


def plant_names() -> tuple[str, ...]:
    """Names of the registered plants, in registration order.

    Returns:
        A tuple of names (the built-in ``"four_chamber"``, ``"four_chamber_quasi_static"``, ``"arm"``
        first), each valid for :func:`plant_entry`.
    """
    return tuple(_REGISTRY)


def plant_entry(name: str) -> PlantEntry:
    """The registered plant ``name``: how a study builds it, its population, targets and working space.

    Args:
        name: a registered plant name (one of :func:`plant_names`), or a robot file (a path ending in
            ``.json``, e.g. ``jaxsoft identify``'s ``twin.json``): that robot's own plant and working space,
            its population the robot and variants around it (``_catalogue.robot_file_entry``).

    Returns:
        The plant's ``PlantEntry``.

    Raises:
        ConfigError: ``name`` is not registered; the message lists the known plants.

    Examples:
        >>> import jaxsoft
        >>> entry = jaxsoft.plant_entry("arm")
        >>> plant = entry.make(entry.default_period_s)      # a SoftArm with a 1 s period
        >>> entry.obs_dim, entry.act_dim, entry.workspace
        (1, 1, 2.4)
        >>> entry.target_array(["arm"], 50).shape           # (trajectories, n_targets, obs_dim)
        (1, 50, 1)
    """
    if isinstance(name, str) and name.lower().endswith(".json") and _FILE_ENTRY:
        return _FILE_ENTRY[0](name)
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise ConfigError(f"unknown plant {name!r}; known plants: {', '.join(_REGISTRY)}, or a robot file "
                          "(a path ending in .json, e.g. jaxsoft identify's twin.json)") from None
