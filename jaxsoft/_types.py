"""Shape-annotated array aliases (jaxtyping), used in annotations; checked at test time only."""

from __future__ import annotations

from jaxtyping import Array, Float, Int, PRNGKeyArray, Scalar

Action = Float[Array, "act"]
Observation = Float[Array, "obs"]
Position2 = Float[Array, "2"]
Pressures4 = Float[Array, "4"]
Trajectory = Float[Array, "steps obs"]
ActionSequence = Float[Array, "steps act"]

__all__ = [
    "Array",
    "Float",
    "Int",
    "PRNGKeyArray",
    "Scalar",
    "Action",
    "Observation",
    "Position2",
    "Pressures4",
    "Trajectory",
    "ActionSequence",
]
