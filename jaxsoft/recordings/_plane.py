"""The plane of motion of 3D tracker positions: the best-fit (least-squares) plane, and the projection onto
it in mm.

The plane passes through the positions' centroid; its normal is the direction of least variance (the last
right singular vector of the centred positions). The in-plane axes are chosen to stay close to the
tracker's own: the first is the tracker axis with the largest projection onto the plane, projected and
normalised; the second completes it in the plane, signed to point along the tracker axis it is closest to.
A robot that moves in the tracker's x-z plane is thus seen with x along x and y along z.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._errors import DatasetError

__all__ = ["Plane", "fit_plane"]


@dataclasses.dataclass(frozen=True)
class Plane:
    """A plane in the tracker's frame (mm): ``centroid (3,)``, in-plane axes ``basis (2, 3)`` (orthonormal
    rows), ``normal (3,)`` (``basis[0] x basis[1]``) and the fit's ``out_of_plane_rms_mm``."""

    centroid: np.ndarray
    basis: np.ndarray
    normal: np.ndarray
    out_of_plane_rms_mm: float
    in_plane_rms_mm: tuple[float, float]

    def project(self, points_mm) -> np.ndarray:
        """``(n, 3)`` tracker positions (mm) -> ``(n, 2)`` in-plane positions (mm, about the centroid)."""
        return (np.asarray(points_mm, np.float64) - self.centroid) @ self.basis.T

    def record(self) -> dict:
        """JSON form, kept in the metadata: in-plane ``p = basis @ (x - centroid)`` for a tracker point ``x``."""
        return {
            "centroid_mm": self.centroid.tolist(),
            "basis": self.basis.tolist(),
            "normal": self.normal.tolist(),
            "out_of_plane_rms_mm": self.out_of_plane_rms_mm,
            "in_plane_rms_mm": list(self.in_plane_rms_mm),
            "rule": "in-plane p = basis @ (x_mm - centroid_mm); least-squares plane through the centroid",
        }


def fit_plane(points_mm, where: str = "positions") -> Plane:
    """The best-fit plane of ``points_mm (n, 3)`` (finite, mm).

    Raises:
        DatasetError: fewer than three points, or points on a line or a single point (no plane).
    """
    p = np.asarray(points_mm, np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise DatasetError(f"{where}: a plane of motion needs 3D positions, got shape {p.shape}")
    if p.shape[0] < 3:
        raise DatasetError(f"{where}: {p.shape[0]} valid positions; a plane of motion needs at least 3")
    centroid = p.mean(axis=0)
    q = p - centroid
    _, s, vt = np.linalg.svd(q, full_matrices=False)
    scale = max(float(s[0]), 1e-300)
    if s[1] <= 1e-9 * scale:
        raise DatasetError(f"{where}: the positions lie on a line (or at one point); there is no plane of "
                           "motion to project onto (give the one coordinate that moves)")
    normal = vt[2] / np.linalg.norm(vt[2])
    axes = np.eye(3)
    in_plane = axes - np.outer(axes @ normal, normal)  # row i: tracker axis i projected onto the plane
    i = int(np.argmax(np.linalg.norm(in_plane, axis=1)))
    e1 = in_plane[i] / np.linalg.norm(in_plane[i])
    e2 = np.cross(normal, e1)
    j = int(np.argmax(np.abs(e2)))
    if e2[j] < 0:
        e2 = -e2
    basis = np.stack([e1, e2])
    normal = np.cross(e1, e2)
    off = q @ normal
    inp = q @ basis.T
    return Plane(centroid=centroid, basis=basis, normal=normal,
                 out_of_plane_rms_mm=float(np.sqrt(np.mean(off ** 2))),
                 in_plane_rms_mm=tuple(float(v) for v in np.sqrt(np.mean(inp ** 2, axis=0))))
