"""The remote environment: Chai3D's finger-proxy (god-object) rendering against planes and boxes.

Each tick the received device position is the *goal*. The proxy (a point that never enters
a solid) moves toward it:

1. along the segment proxy → goal until the first surface it would cross, stopping ε
   outside (constraint 1, normal n₀); with no surface in the way it reaches the goal; a
   proxy already resting on that surface stays put (no creep of ε·tan θ per tick);
2. toward the goal projected onto constraint 1's plane, where the friction cone decides
   how far (below); a surface crossed on the way is constraint 2;
3. along the line where the two constraint planes meet, toward the goal's projection on
   it; a third surface crossed stops it (constraint 3). No friction on edges and corners.

Force on the hand: F = k (proxy − goal) + viscosity, k = max-stiffness fraction × the
device's 3000 N/m (0.4 × 3000 = 1200 N/m); clamped to 8 N by the device driver.

Friction (Chai3D's ``testFrictionAndMoveProxy``): d = depth of the goal below constraint
plane 1, θ = angle between (proxy − goal) and n₀.
* sticking → slipping when θ > atan(μs); slipping → sticking when θ < h · atan(μd), h = 0.6;
  (when μd > μs it always slips; out of contact the state resets to slipping, as in Chai3D);
* friction radius ρ = μ · d (μ = μs sticking, μd slipping); if the proxy is farther than ρ
  from the projected goal it is pulled onto that radius, otherwise it stays.
So the tangential force is at most μ times the normal force.

Solids: a :class:`Plane` is the half-space behind a point and an outward normal; a
:class:`Box` the open axis-aligned box between two corners. A :class:`Scene` is their union.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numba import njit

from ..errors import ConfigError

__all__ = ["Plane", "Box", "Scene", "ContactParams", "FingerProxy", "proxy_step"]

_PARALLEL = 1e-15  # |segment component| (m) treated as parallel to a face
_TINY = 1e-12  # distances (m) treated as zero


@dataclass(frozen=True)
class Plane:
    """Half-space solid {x : n·(x − point) < 0}: ``normal`` points out into free space."""

    point_m: tuple[float, float, float]
    normal: tuple[float, float, float]

    def __post_init__(self) -> None:
        n = np.asarray(self.normal, dtype=np.float64)
        norm = float(np.linalg.norm(n))
        if n.shape != (3,) or not norm > 0 or len(self.point_m) != 3:
            raise ConfigError(f"Plane needs a 3-D point and a non-zero 3-D normal; got {self.point_m!r}, "
                              f"{self.normal!r}")
        object.__setattr__(self, "normal", tuple(float(v) for v in n / norm))
        object.__setattr__(self, "point_m", tuple(float(v) for v in self.point_m))

    @property
    def offset_m(self) -> float:
        """c in n·x = c (the surface)."""
        return float(np.dot(self.normal, self.point_m))


@dataclass(frozen=True)
class Box:
    """Axis-aligned solid box ``low_m < x < high_m`` (per axis)."""

    low_m: tuple[float, float, float]
    high_m: tuple[float, float, float]

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.low_m, float), np.asarray(self.high_m, float)
        if lo.shape != (3,) or hi.shape != (3,) or not (hi > lo).all():
            raise ConfigError(f"Box needs low_m < high_m on every axis; got {self.low_m!r}, {self.high_m!r}")
        object.__setattr__(self, "low_m", tuple(float(v) for v in lo))
        object.__setattr__(self, "high_m", tuple(float(v) for v in hi))


@dataclass(frozen=True)
class Scene:
    """The remote world: a union of planes and boxes."""

    planes: tuple[Plane, ...] = ()
    boxes: tuple[Box, ...] = ()

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(P, 4) rows (nx, ny, nz, c) and (B, 6) rows (low xyz, high xyz), for the jitted loop."""
        planes = np.array([[*p.normal, p.offset_m] for p in self.planes], dtype=np.float64).reshape(-1, 4)
        boxes = np.array([[*b.low_m, *b.high_m] for b in self.boxes], dtype=np.float64).reshape(-1, 6)
        return planes, boxes

    def inside(self, points_m: np.ndarray) -> np.ndarray:
        """bool (n,): which points lie strictly inside a solid."""
        pts = np.atleast_2d(np.asarray(points_m, dtype=np.float64))
        out = np.zeros(pts.shape[0], dtype=bool)
        for p in self.planes:
            out |= pts @ np.asarray(p.normal) < p.offset_m
        for b in self.boxes:
            out |= ((pts > np.asarray(b.low_m)) & (pts < np.asarray(b.high_m))).all(axis=1)
        return out

    def to_dict(self) -> dict[str, Any]:
        return {"planes": [asdict(p) for p in self.planes], "boxes": [asdict(b) for b in self.boxes]}


@dataclass(frozen=True)
class ContactParams:
    """Material and algorithm parameters (the paper's: max stiffness 0.4, μs 1.0, μd 0.7, no viscosity)."""

    max_stiffness_fraction: float = 0.4  # of the device's max stiffness (3000 N/m for the Falcon)
    device_max_stiffness_n_per_m: float = 3000.0
    static_friction: float = 1.0  # μs
    dynamic_friction: float = 0.7  # μd
    hysteresis: float = 0.6  # slip → stick when θ < hysteresis · atan(μd)
    viscosity_ns_per_m: float = 0.0  # F = −b v inside an object; 0 = "No Viscosity"
    epsilon_m: float = 1e-7  # the proxy stays this far outside a surface

    def __post_init__(self) -> None:
        checks = {
            "max_stiffness_fraction": self.max_stiffness_fraction > 0,
            "device_max_stiffness_n_per_m": self.device_max_stiffness_n_per_m > 0,
            "static_friction": self.static_friction >= 0,
            "dynamic_friction": self.dynamic_friction >= 0,
            "hysteresis": 0 <= self.hysteresis <= 1,
            "viscosity_ns_per_m": self.viscosity_ns_per_m >= 0,
            "epsilon_m": 0 < self.epsilon_m < 1e-3,
        }
        for name, ok in checks.items():
            if not ok:
                raise ConfigError(f"ContactParams.{name} is out of range: {getattr(self, name)!r}")

    @property
    def stiffness_n_per_m(self) -> float:
        """k = fraction × device max stiffness (0.4 × 3000 = 1200 N/m)."""
        return self.max_stiffness_fraction * self.device_max_stiffness_n_per_m

    def to_dict(self) -> dict[str, float]:
        d = asdict(self)
        d["stiffness_n_per_m"] = self.stiffness_n_per_m
        return d

    def vector(self) -> np.ndarray:
        """(k, μs, μd, hysteresis, ε, b) for the jitted loop."""
        return np.array([self.stiffness_n_per_m, self.static_friction, self.dynamic_friction,
                         self.hysteresis, self.epsilon_m, self.viscosity_ns_per_m])


@njit(cache=True, nogil=True)
def _first_hit(ax, ay, az, bx, by, bz, planes, boxes):  # pragma: no cover - compiled
    """First surface the segment a → b enters: (t in [0, 1] or 2.0 if none, nx, ny, nz, c)."""
    best_t, hnx, hny, hnz, hc = 2.0, 0.0, 0.0, 0.0, 0.0
    for i in range(planes.shape[0]):
        nx, ny, nz, c = planes[i, 0], planes[i, 1], planes[i, 2], planes[i, 3]
        da = nx * ax + ny * ay + nz * az - c
        db = nx * bx + ny * by + nz * bz - c
        if da < 0.0:  # start already inside (round-off): push out through this plane now
            t = 0.0
        elif db < 0.0:
            t = da / (da - db)
        else:
            continue
        if t < best_t:
            best_t, hnx, hny, hnz, hc = t, nx, ny, nz, c
    a = (ax, ay, az)
    d = (bx - ax, by - ay, bz - az)
    for i in range(boxes.shape[0]):
        t_in, t_out, axis_in, side_in = -1e300, 1e300, -1, 0.0
        inside_depth, inside_axis, inside_side = 1e300, -1, 0.0
        miss = False
        for k in range(3):
            lo, hi = boxes[i, k], boxes[i, 3 + k]
            # depth to the nearest face on this axis, in case a starts inside
            if a[k] - lo < inside_depth:
                inside_depth, inside_axis, inside_side = a[k] - lo, k, -1.0
            if hi - a[k] < inside_depth:
                inside_depth, inside_axis, inside_side = hi - a[k], k, 1.0
            if abs(d[k]) < _PARALLEL:
                if a[k] <= lo or a[k] >= hi:
                    miss = True
                    break
                continue
            t1 = (lo - a[k]) / d[k]
            t2 = (hi - a[k]) / d[k]
            enter, leave, side = (t1, t2, -1.0) if t1 < t2 else (t2, t1, 1.0)
            if enter > t_in:
                t_in, axis_in, side_in = enter, k, side
            if leave < t_out:
                t_out = leave
        if miss or t_in >= t_out or t_out <= 0.0 or t_in > 1.0:
            continue
        if t_in < 0.0:  # a is inside the box: leave through the nearest face at once
            t_in, axis_in, side_in = 0.0, inside_axis, inside_side
        if t_in < best_t:
            c = side_in * (boxes[i, 3 + axis_in] if side_in > 0 else boxes[i, axis_in])
            best_t, hc = t_in, c
            hnx = side_in if axis_in == 0 else 0.0
            hny = side_in if axis_in == 1 else 0.0
            hnz = side_in if axis_in == 2 else 0.0
    return best_t, hnx, hny, hnz, hc


@njit(cache=True, nogil=True)
def _onto_face(px, py, pz, nx, ny, nz, c, eps):  # pragma: no cover - compiled
    """Move p along n so that it lies exactly ε outside the face n·x = c."""
    s = c + eps - (nx * px + ny * py + nz * pz)
    return px + s * nx, py + s * ny, pz + s * nz


@njit(cache=True, nogil=True)
def proxy_step(proxy, goal, planes, boxes, mus, mud, hysteresis, eps, slipping):  # pragma: no cover
    """One finger-proxy update: moves ``proxy`` (3,) in place toward ``goal`` (3,).

    Returns (number of constraints 0..3, slipping state after the step).
    """
    gx, gy, gz = goal[0], goal[1], goal[2]
    # stage 1: proxy → goal
    t, nx, ny, nz, c = _first_hit(proxy[0], proxy[1], proxy[2], gx, gy, gz, planes, boxes)
    if t > 1.0:
        proxy[0], proxy[1], proxy[2] = gx, gy, gz
        return 0, True
    if nx * proxy[0] + ny * proxy[1] + nz * proxy[2] - c <= 2.0 * eps:
        # already resting on this surface: no tangential creep of ε·tan θ per tick
        px, py, pz = proxy[0], proxy[1], proxy[2]
    else:
        px = proxy[0] + t * (gx - proxy[0])
        py = proxy[1] + t * (gy - proxy[1])
        pz = proxy[2] + t * (gz - proxy[2])
    px, py, pz = _onto_face(px, py, pz, nx, ny, nz, c, eps)
    # stage 2: toward the goal projected onto constraint plane 1 (ε outside)
    tx, ty, tz = _onto_face(gx, gy, gz, nx, ny, nz, c, eps)
    t2, mx, my, mz, c2 = _first_hit(px, py, pz, tx, ty, tz, planes, boxes)
    if t2 > 1.0:
        # friction cone (Chai3D testFrictionAndMoveProxy)
        if mus == 0.0 and mud == 0.0:
            proxy[0], proxy[1], proxy[2] = tx, ty, tz
            return 1, True
        ux, uy, uz = px - gx, py - gy, pz - gz
        dist = math.sqrt(ux * ux + uy * uy + uz * uz)
        depth = abs(ux * nx + uy * ny + uz * nz)
        cos_theta = (ux * nx + uy * ny + uz * nz) / dist if dist > _TINY else 1.0
        theta = math.acos(min(1.0, max(-1.0, cos_theta)))
        if mud > mus:
            slipping = True
        elif slipping:
            slipping = not (theta < hysteresis * math.atan(mud))
        else:
            slipping = theta > math.atan(mus)
        mu = mud if slipping else mus
        radius = depth * mu
        rx, ry, rz = px - tx, py - ty, pz - tz
        r = math.sqrt(rx * rx + ry * ry + rz * rz)
        if r > radius and r >= _TINY:
            s = radius / r  # pulled onto the friction radius around the projected goal
            proxy[0], proxy[1], proxy[2] = tx + s * rx, ty + s * ry, tz + s * rz
        else:
            proxy[0], proxy[1], proxy[2] = px, py, pz  # inside the cone: stays
        return 1, slipping
    qx = px + t2 * (tx - px)
    qy = py + t2 * (ty - py)
    qz = pz + t2 * (tz - pz)
    qx, qy, qz = _onto_face(qx, qy, qz, mx, my, mz, c2, eps)
    # stage 3: along the edge where the two constraint planes meet
    lx, ly, lz = ny * mz - nz * my, nz * mx - nx * mz, nx * my - ny * mx
    ln = math.sqrt(lx * lx + ly * ly + lz * lz)
    if ln < 1e-9:
        proxy[0], proxy[1], proxy[2] = qx, qy, qz
        return 2, slipping
    lx, ly, lz = lx / ln, ly / ln, lz / ln
    s = (gx - qx) * lx + (gy - qy) * ly + (gz - qz) * lz
    ex, ey, ez = qx + s * lx, qy + s * ly, qz + s * lz
    t3, kx, ky, kz, c3 = _first_hit(qx, qy, qz, ex, ey, ez, planes, boxes)
    if t3 > 1.0:
        proxy[0], proxy[1], proxy[2] = ex, ey, ez
        return 2, slipping
    fx, fy, fz = qx + t3 * (ex - qx), qy + t3 * (ey - qy), qz + t3 * (ez - qz)
    fx, fy, fz = _onto_face(fx, fy, fz, kx, ky, kz, c3, eps)
    proxy[0], proxy[1], proxy[2] = fx, fy, fz
    return 3, slipping


class FingerProxy:
    """The finger-proxy as a stateful object, one goal at a time (tests, interactive use).

    ``step(goal)`` returns (force N (3,), constraints, slipping) with F = k (proxy − goal),
    without the device's force clamp or viscosity (the simulator's loop adds those).
    """

    def __init__(self, scene: Scene, contact: ContactParams | None = None,
                 start_m: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        self.scene = scene
        self.contact = contact or ContactParams()
        self._planes, self._boxes = scene.arrays()
        if scene.inside(np.asarray(start_m)).any():
            raise ConfigError(f"FingerProxy start {start_m} is inside a solid; start in free space")
        self.proxy = np.array(start_m, dtype=np.float64)
        self.slipping = True

    def step(self, goal_m: np.ndarray) -> tuple[np.ndarray, int, bool]:
        goal = np.ascontiguousarray(goal_m, dtype=np.float64).reshape(3)
        c = self.contact
        n, self.slipping = proxy_step(self.proxy, goal, self._planes, self._boxes, c.static_friction,
                                      c.dynamic_friction, c.hysteresis, c.epsilon_m, self.slipping)
        return c.stiffness_n_per_m * (self.proxy - goal), int(n), bool(self.slipping)
