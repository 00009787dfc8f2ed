"""The controller registry: one vocabulary of controller names for every command and study.

Each :class:`ControllerEntry` says what a controller needs (a trained network or not), which of its
parameters a study may vmap across runs (``w`` for the hybrids), and how to build ``(controller, params)``
from a :class:`BuildSpec`: the plant's shapes and position scale (from its plant entry or its dataset;
no robot's value is assumed here) and, where needed, the offline network. A new controller is one module
plus one :func:`register_controller` line at the bottom of this file.

The weight ``w`` of the hybrids is written ``--w`` on every command; :func:`parse_w` is its one validator
(one value, a list ``V1,V2`` or a grid ``START:STOP:COUNT``, every value in ``[0, 1]``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from .._errors import ConfigError

__all__ = ["BuildSpec", "ControllerEntry", "build_controller", "controller_entry", "controller_names",
           "parse_w", "register_controller", "valid_w"]


@dataclasses.dataclass(frozen=True)
class BuildSpec:
    """What building a controller for one plant needs.

    Attributes:
        pos_scale: the plant's position units per normalised unit (its working space's half-side), e.g.
            ``plant_entry(name).position_scale`` or half the side measured from its dataset.
        obs_dim: observed coordinates (2 for the four-chamber robot, 1 for the arm).
        act_dim: actuators; ``None`` (the default) is ``obs_dim``.
        pos_offset: centre of the working space (``(obs_dim,)``), or ``None`` for the origin.
        network: ``(LSTMConfig, params)`` of the offline network, for the controllers that need one.
        w: the hybrids' weight of the online action (scalar or one value per run).
        solver: the kinematics controller's solver (``"iterative"`` as the paper, or ``"ridge"``).
        units: the kinematics fit's units (``"normalised"``, or ``"mm"`` as the paper's raw fit).
        identified: ``(controller, params)`` of a model-based controller identified on the plant's data
            (the CC baseline, from the study that identifies it), for the entries that need one.

    Examples:
        >>> import jaxsoft
        >>> spec = jaxsoft.BuildSpec(pos_scale=jaxsoft.plant_entry("four_chamber").position_scale)  # mm
        >>> controller, params = jaxsoft.build_controller("kinematics", spec)
    """

    pos_scale: float
    obs_dim: int = 2
    act_dim: int | None = None
    pos_offset: Any = None
    network: tuple | None = None
    w: Any = 0.1
    solver: str = "iterative"
    units: str = "normalised"
    identified: tuple | None = None

    @property
    def actuators(self) -> int:
        return self.obs_dim if self.act_dim is None else self.act_dim


@dataclasses.dataclass(frozen=True)
class ControllerEntry:
    """One registered controller.

    Attributes:
        name: its name on every command line and in every study's output.
        build: ``build(spec: BuildSpec) -> (controller, params)``.
        description: one line for ``--help`` and the docs.
        needs_network: it needs a trained offline network (``--checkpoint``).
        vmapped: names of its parameters a study may give one value per run (``("w",)`` for the hybrids).
        online_only: it has no offline network (w = 1 in a sweep).
        needs_identification: it is identified on the plant's data first (``BuildSpec.identified``).
    """

    name: str
    build: Callable[[BuildSpec], tuple[Any, Any]]
    description: str
    needs_network: bool = False
    vmapped: tuple[str, ...] = ()
    online_only: bool = False
    needs_identification: bool = False


_REGISTRY: dict[str, ControllerEntry] = {}


def register_controller(entry: ControllerEntry) -> ControllerEntry:
    """Add ``entry`` to the registry, so that every command and study (``--controller NAME``) and
    :func:`build_controller` find it by its name.

    Args:
        entry: the controller's ``ControllerEntry``; its ``name`` must not be registered yet.

    Returns:
        ``entry`` itself.

    Raises:
        ValueError: a controller named ``entry.name`` is registered already.

    Examples:
        >>> import dataclasses, jaxsoft
        >>> def ridge(spec):                                 # the kinematics fit by ridge regression
        ...     return jaxsoft.build_controller("kinematics", dataclasses.replace(spec, solver="ridge"))
        >>> entry = jaxsoft.ControllerEntry("kinematics-ridge", ridge, "the kinematics fit by ridge",
        ...                                 online_only=True)
        >>> jaxsoft.register_controller(entry) is entry
        True
        >>> "kinematics-ridge" in jaxsoft.controller_names()
        True
    """
    if entry.name in _REGISTRY:
        raise ValueError(f"controller {entry.name!r} is registered already")
    _REGISTRY[entry.name] = entry
    return entry


def controller_names() -> tuple[str, ...]:
    """Every registered controller's name, in registration order.

    Returns:
        A tuple of names (the built-in ``"lstm"``, ``"kinematics"``, ``"jacobian"``, ``"arx"``,
        ``"hybrid"``, ``"hybrid-jacobian"``, ``"hybrid-arx"``, ``"cc"``, ``"adaptive"`` first), each valid
        for :func:`controller_entry` and :func:`build_controller`.
    """
    return tuple(_REGISTRY)


def controller_entry(name: str) -> ControllerEntry:
    """The registry entry of ``name``: what the controller needs and how it is built.

    Args:
        name: a registered controller name (one of :func:`controller_names`).

    Returns:
        The controller's ``ControllerEntry``.

    Raises:
        ConfigError: ``name`` is not registered; the message names the allowed names.
    """
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ConfigError(f"unknown controller {name!r}; allowed: {', '.join(_REGISTRY)}") from None


def build_controller(name: str, spec: BuildSpec) -> tuple[Any, Any]:
    """``(controller, params)`` of the registered controller ``name`` for the plant ``spec`` describes.

    Args:
        name: a registered controller name (one of :func:`controller_names`).
        spec: the plant's shapes and position scale, and the offline network (``spec.network``) or the
            identified model (``spec.identified``) for the controllers that need one.

    Returns:
        ``(controller, params)``: the controller's static object (its ``init`` / ``step`` pair) and its
        parameter pytree, ready for :func:`jaxsoft.closed_loop` or :class:`jaxsoft.HostController`.

    Raises:
        ConfigError: unknown name; a network or an identified model the controller needs is missing; or
            the network's observation / action sizes differ from the plant's.

    Examples:
        >>> import jaxsoft
        >>> spec = jaxsoft.BuildSpec(pos_scale=30.47)          # mm: half the paper's 60.94 mm side
        >>> kin, kin_params = jaxsoft.build_controller("kinematics", spec)
        >>> config, lstm_params, _ = jaxsoft.load_checkpoint("runs/lstm/lstm.msgpack")
        >>> spec = jaxsoft.BuildSpec(pos_scale=30.47, network=(config, lstm_params), w=0.1)
        >>> hybrid, hybrid_params = jaxsoft.build_controller("hybrid", spec)
    """
    entry = controller_entry(name)
    if entry.needs_network and spec.network is None:
        raise ConfigError(f"controller {name!r} needs a trained network (--checkpoint)")
    if entry.needs_identification and spec.identified is None:
        raise ConfigError(f"controller {name!r} is identified on the plant's data first: give BuildSpec.identified")
    if spec.network is not None:
        cfg = spec.network[0]
        if (cfg.obs_dim, cfg.act_dim) != (spec.obs_dim, spec.actuators):
            raise ConfigError(f"the network is for {cfg.obs_dim} coordinates / {cfg.act_dim} actuators, the plant "
                              f"has {spec.obs_dim} / {spec.actuators}")
    return entry.build(spec)


def valid_w(values) -> bool:
    """The one rule for values of the hybrid's weight ``w``: a non-empty sequence of distinct finite numbers
    in ``[0, 1]``. Every command's flag (:func:`parse_w`) and every study configuration checks it here."""
    import numpy as np

    try:
        w = np.asarray(values, float)
    except (TypeError, ValueError):
        return False
    return bool(w.ndim == 1 and w.size > 0 and np.all(np.isfinite(w)) and np.all((w >= 0) & (w <= 1))
                and len(set(np.round(w, 12).tolist())) == w.size)


def parse_w(text: str, flag: str = "--w", *, single: bool = False) -> tuple[float, ...] | float:
    """The one validator of the hybrid's weight ``w``: ``V``, ``V1,V2,...`` or ``START:STOP:COUNT`` (both
    ends included), every value in ``[0, 1]`` and distinct.

    Args:
        text: the flag's value as typed, e.g. ``"0.1"``, ``"0,0.5,1"`` or ``"0:1:11"``.
        flag: the flag's name, used in error messages.
        single: exactly one value is allowed, and it is returned as a float.

    Returns:
        The values as a tuple of floats, or one float with ``single=True``.

    Raises:
        ConfigError: unparsable text, a value outside ``[0, 1]``, repeated values, or more than one value
            with ``single=True``; the message names ``flag``.

    Examples:
        >>> import jaxsoft
        >>> jaxsoft.parse_w("0:1:5")
        (0.0, 0.25, 0.5, 0.75, 1.0)
        >>> jaxsoft.parse_w("0.1,0.5")
        (0.1, 0.5)
        >>> jaxsoft.parse_w("0.1", single=True)
        0.1
    """
    from .._values import parse_values

    values = parse_values(text, flag, low=0.0, high=1.0)
    if not valid_w(values):
        raise ConfigError(f"{flag}: values must be distinct numbers in [0, 1], got {text!r}")
    if single:
        if len(values) != 1:
            raise ConfigError(f"{flag} takes one value in [0, 1] here, got {text!r}")
        return values[0]
    return values


# --- the builders ------------------------------------------------------------------------------------


def _kinematics(spec: BuildSpec):
    from ._kinematics import KinematicsController

    c = KinematicsController(obs_dim=spec.obs_dim, act_dim=spec.actuators, solver=spec.solver)
    return c, c.default_params(spec.pos_scale, spec.pos_offset, units=spec.units)


def _jacobian(spec: BuildSpec):
    from ._jacobian import JacobianController

    c = JacobianController(obs_dim=spec.obs_dim, act_dim=spec.actuators)
    return c, c.default_params(spec.pos_scale)


def _arx(spec: BuildSpec):
    from ._arx import ARXController

    c = ARXController(obs_dim=spec.obs_dim, act_dim=spec.actuators)
    return c, c.default_params(spec.pos_scale)


def _lstm(spec: BuildSpec):
    from ._lstm import LSTMController

    return LSTMController(spec.network[0]), spec.network[1]


def _hybrid_of(online: Callable[[BuildSpec], tuple[Any, Any]]):
    def build(spec: BuildSpec):
        from ._factory import make_hybrid

        ctrl, params = online(spec)
        return make_hybrid(spec.network[0], spec.network[1], kinematics=ctrl, kinematics_params=params, w=spec.w)

    return build


def _adaptive(spec: BuildSpec):
    from ._adaptive import AdaptiveHybridController, adaptive_params
    from ._lstm import LSTMController

    kin, kin_params = _kinematics(spec)
    return AdaptiveHybridController(LSTMController(spec.network[0]), kin), adaptive_params(spec.network[1], kin_params)


register_controller(ControllerEntry("lstm", _lstm, "the offline LSTM alone (Eq. 2)", needs_network=True))
register_controller(ControllerEntry("kinematics", _kinematics, "the online 2x2 kinematics fit alone (Eq. 3-4, K)",
                                    online_only=True))
register_controller(ControllerEntry("jacobian", _jacobian, "an online Broyden Jacobian controller", online_only=True))
register_controller(ControllerEntry("arx", _arx, "an online ARX model inverted for the action", online_only=True))
register_controller(ControllerEntry("hybrid", _hybrid_of(_kinematics), "w a_K + (1 - w) a_LSTM (Eq. 5)",
                                    needs_network=True, vmapped=("w",)))
register_controller(ControllerEntry("hybrid-jacobian", _hybrid_of(_jacobian), "the hybrid with the Jacobian online",
                                    needs_network=True, vmapped=("w",)))
register_controller(ControllerEntry("hybrid-arx", _hybrid_of(_arx), "the hybrid with the ARX controller online",
                                    needs_network=True, vmapped=("w",)))
register_controller(ControllerEntry("cc", lambda spec: spec.identified,
                                    "the constant-curvature model-based baseline, identified on the plant's data",
                                    online_only=True, needs_identification=True))
register_controller(ControllerEntry("adaptive", _adaptive, "the hybrid with w adapted online from both errors",
                                    needs_network=True))
