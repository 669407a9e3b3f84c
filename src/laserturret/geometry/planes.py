"""Planes and ray-plane intersection (thesis eq. 1.17-1.19).

A ray is ``p(s) = origin + s * direction`` with ``s >= 0``; it hits a plane in front
of its origin when the solution ``s_I`` of ``n . (origin + s d - point) = 0`` is
positive. Works on single rays (shape ``(3,)``) and batches (shape ``(N, 3)``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: |n . d| below this (with d of unit length) counts as parallel: the hit would be
#: farther than any range we accept (1e-9 rad of grazing angle is ~1e9 m away).
PARALLEL_EPS = 1e-9


@dataclass(frozen=True, slots=True)
class Plane:
    """A plane through ``point`` (metres) with unit ``normal``, both in one frame."""

    point: tuple[float, float, float]
    normal: tuple[float, float, float]

    @staticmethod
    def make(point: tuple[float, float, float], normal: tuple[float, float, float]) -> Plane:
        """A plane with ``normal`` scaled to unit length.

        Raises:
            ValueError: ``normal`` is (nearly) the zero vector.
        """
        n = np.asarray(normal, dtype=np.float64)
        norm = float(np.linalg.norm(n))
        if norm < 1e-12:
            raise ValueError("plane normal must not be zero")
        unit = n / norm
        return Plane(
            (float(point[0]), float(point[1]), float(point[2])),
            (float(unit[0]), float(unit[1]), float(unit[2])),
        )

    @staticmethod
    def horizontal(z_m: float = 0.0) -> Plane:
        """The horizontal plane at height ``z_m`` (the floor for ``z_m = 0``), normal up."""
        return Plane((0.0, 0.0, float(z_m)), (0.0, 0.0, 1.0))


FLOOR = Plane.horizontal(0.0)


def ray_plane_parameter(origin: FloatArray, direction: FloatArray, plane: Plane) -> FloatArray:
    """The ray parameter ``s_I`` of the hit (eq. 1.19), NaN where the ray is parallel.

    Args:
        origin: ray origins, shape ``(3,)`` or ``(N, 3)``, metres.
        direction: ray directions of the same shape; need not be unit length (then
            ``s`` is in units of ``|direction|``).
        plane: the plane, in the same frame as the rays.

    Returns:
        ``s_I`` with shape ``()`` or ``(N,)``; negative where the plane lies behind
        the origin, NaN where ``|n . d| <= PARALLEL_EPS * |d|``.
    """
    n = np.asarray(plane.normal)
    denom = direction @ n
    numer = (np.asarray(plane.point) - origin) @ n
    scale = np.linalg.norm(direction, axis=-1)
    parallel = np.abs(denom) <= PARALLEL_EPS * scale
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(parallel, np.nan, numer / np.where(parallel, 1.0, denom))
    return np.asarray(s, dtype=np.float64)


def intersect_ray_plane(
    origin: FloatArray, direction: FloatArray, plane: Plane
) -> FloatArray | None:
    """The point where one ray hits ``plane`` in front of its origin, or ``None``.

    ``None`` when the ray is parallel to the plane or the plane is behind (or at)
    the origin. Shapes ``(3,)``.
    """
    s = float(ray_plane_parameter(origin, direction, plane))
    if not np.isfinite(s) or s <= 0.0:
        return None
    return np.asarray(origin + s * direction, dtype=np.float64)
