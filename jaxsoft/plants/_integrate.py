"""One control period of an ODE with the input held (zero-order hold), integrated by diffrax."""

from __future__ import annotations

from typing import Callable

import diffrax
import jax
import jax.numpy as jnp


_SOLVERS = {
    "tsit5": diffrax.Tsit5,
    "kvaerno3": lambda: diffrax.Kvaerno3(root_finder=diffrax.VeryChord(rtol=1e-5, atol=1e-8)),
}
SOLVER_NAMES = tuple(_SOLVERS)


def hold_solve(
    vector_field: Callable,
    y0,
    args,
    duration,
    *,
    n_steps: int,
    adaptive: bool = False,
    solver: str = "tsit5",
    rtol: float = 1e-6,
    atol: float = 1e-8,
    max_steps: int = 4096,
    forward_mode: bool = False,
):
    """Integrate ``dy/dt = vector_field(t, y, args)`` from 0 to ``duration`` (s) and return ``y(duration)``.

    With ``adaptive=False`` (default) this takes ``n_steps`` fixed Tsit5 steps, so the cost is the same
    for every robot of a vmapped population and the result is differentiable by ordinary reverse mode.
    With ``adaptive=True`` a PID step-size controller is used with ``dt0 = duration / n_steps``.
    ``solver`` is ``"tsit5"`` (explicit, 5th order) or ``"kvaerno3"`` (L-stable implicit, 3rd order; for
    multi-link chains, whose relative-joint modes are fast and heavily damped).
    ``forward_mode=True`` differentiates the solve in forward mode (``diffrax.ForwardMode``): ``jax.jvp`` /
    ``jax.jacfwd`` then work (cheap for a few parameters) and reverse mode does not.
    """
    duration = jnp.asarray(duration)
    dt0 = duration / n_steps
    if adaptive:
        controller = diffrax.PIDController(rtol=rtol, atol=atol)
        steps = max_steps
    else:
        controller = diffrax.ConstantStepSize()
        steps = n_steps + 1
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(vector_field),
        _SOLVERS[solver](),
        t0=0.0,
        t1=duration,
        dt0=dt0,
        y0=y0,
        args=args,
        stepsize_controller=controller,
        saveat=diffrax.SaveAt(t1=True),
        max_steps=steps,
        throw=False,
        **({"adjoint": diffrax.ForwardMode()} if forward_mode else {}),
    )
    return jax.tree_util.tree_map(lambda leaf: leaf[-1], sol.ys)
