"""The nine named datasets: a remote scene and an operator's plan for each movement type.

Device frame (Chai3D): x toward the operator, y to the right, z up; metres. A rigid
"table" top lies at z = −15 mm (the ground plane); the operator starts above it. Every
random choice (timing, amplitude, force, place) is drawn from the generator passed in, so
one seed fixes the plan. Contact forces are planned through the arm/surface spring series
(:func:`lefo.sim.operator.press_depth_m`); what the hand actually feels comes out of the
closed loop. Default lengths follow the paper's archive (8–12 k samples at 1 kHz).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .operator import MotionPlan, OperatorParams, press_depth_m
from .proxy import Box, Plane, Scene

__all__ = ["Scenario", "DATASETS", "GROUND_Z_M"]

GROUND_Z_M = -0.015  # the table top (m)
_GROUND = Scene(planes=(Plane((0.0, 0.0, GROUND_Z_M), (0.0, 0.0, 1.0)),))
# a block standing on the table's far left: its top at the table height (normal +z) and
# its right-hand wall at y = 0 (normal +y), tapped in turns
_STEP = Scene(boxes=(Box((-0.08, -0.08, -0.10), (0.08, 0.0, GROUND_Z_M)),))

PlanFn = Callable[[np.random.Generator, float, OperatorParams, float], tuple[MotionPlan, dict[str, Any]]]


@dataclass(frozen=True)
class Scenario:
    """One dataset: its name, a one-line description, default length, scene and plan."""

    name: str
    description: str
    default_duration_s: float
    scene: Scene
    plan: PlanFn  # (rng, duration_s, operator, surface stiffness N/m) -> (plan, summary)


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _taps(rng, duration, op, k, *, normal_axis: int, sign: float, surface: float,
          site: np.ndarray, plan: MotionPlan, count: int | None, forces: list[float]) -> int:
    """Append taps on a surface (normal along ``normal_axis`` pointing ``sign``); returns how many."""
    done = 0
    grip = 0.7  # a firm grip: the stiff taps then rarely bounce
    while plan.duration_s < duration and (count is None or done < count):
        iti = float(np.clip(rng.normal(0.6, 0.06), 0.45, 0.8))  # inter-tap interval (s)
        force = _u(rng, 0.8, 2.0)  # static force of the intended press; the impact adds to it
        depth = press_depth_m(force, grip, op, k)
        hover = _u(rng, 0.003, 0.006)
        spot = site + np.where(np.arange(3) == normal_axis, 0.0, rng.normal(0.0, 0.0012, 3))
        press, up = spot.copy(), spot.copy()
        press[normal_axis] = surface - sign * depth
        up[normal_axis] = surface + sign * hover
        down_s, dwell_s, up_s = _u(rng, 0.16, 0.2), _u(rng, 0.02, 0.05), _u(rng, 0.15, 0.2)
        plan.move(press, down_s, grip).hold(dwell_s).move(up, up_s)
        rest = iti - (down_s + dwell_s + up_s)
        if rest > 0:
            plan.hold(rest)
        forces.append(round(force, 3))
        done += 1
    return done


def _tapping_z(rng, duration, op, k):
    site = np.array([_u(rng, -0.004, 0.004), _u(rng, -0.004, 0.004), GROUND_Z_M])
    plan = MotionPlan(start=site + [0.0, 0.0, 0.006], grip=0.3).hold(_u(rng, 0.2, 0.4))
    forces: list[float] = []
    n = _taps(rng, duration, op, k, normal_axis=2, sign=1.0, surface=GROUND_Z_M, site=site,
              plan=plan, count=None, forces=forces)
    return plan, {"taps": n, "target_force_n": forces}


def _tapping_yz(rng, duration, op, k):
    x = _u(rng, -0.004, 0.004)
    top = np.array([x, -0.015, GROUND_Z_M])  # on the block's top, tapped along −z
    side = np.array([x, 0.0, GROUND_Z_M - 0.014])  # on its wall, tapped along −y
    corner = np.array([x, 0.009, GROUND_Z_M + 0.007])  # up and out, to go round the edge
    plan = MotionPlan(start=top + [0.0, 0.0, 0.006], grip=0.3).hold(_u(rng, 0.2, 0.4))
    forces: list[float] = []
    faces: list[str] = []
    on_top = True
    while plan.duration_s < duration:
        count = int(rng.integers(3, 6))
        if on_top:
            n = _taps(rng, duration, op, k, normal_axis=2, sign=1.0, surface=GROUND_Z_M, site=top,
                      plan=plan, count=count, forces=forces)
            plan.move(corner, _u(rng, 0.3, 0.4)).move(side + [0.0, 0.006, 0.0], _u(rng, 0.3, 0.4))
        else:
            n = _taps(rng, duration, op, k, normal_axis=1, sign=1.0, surface=0.0, site=side,
                      plan=plan, count=count, forces=forces)
            plan.move(corner, _u(rng, 0.3, 0.4)).move(top + [0.0, 0.0, 0.006], _u(rng, 0.3, 0.4))
        faces += ["z" if on_top else "y"] * n
        on_top = not on_top
    return plan, {"taps": len(forces), "tapped_face": "".join(faces), "target_force_n": forces}


def _tap_and_hold(speed: str):
    fast = speed == "fast"

    def make(rng, duration, op, k):
        site = np.array([_u(rng, -0.004, 0.004), _u(rng, -0.004, 0.004), GROUND_Z_M])
        plan = MotionPlan(start=site + [0.0, 0.0, 0.006], grip=0.2).hold(_u(rng, 0.2, 0.4))
        forces: list[float] = []
        while plan.duration_s < duration:
            force = _u(rng, 1.8, 3.2) if fast else _u(rng, 2.0, 3.5)
            depth = press_depth_m(force, 0.7, op, k)
            spot = site + np.append(rng.normal(0.0, 0.0015, 2), 0.0)
            press = spot - [0.0, 0.0, depth]
            hover = spot + [0.0, 0.0, _u(rng, 0.004, 0.007)]
            if fast:
                down, hold, up, rest = (_u(rng, 0.17, 0.23), _u(rng, 0.7, 1.1),
                                        _u(rng, 0.12, 0.18), _u(rng, 0.25, 0.45))
            else:
                down, hold, up, rest = (_u(rng, 0.6, 0.9), _u(rng, 1.3, 1.9),
                                        _u(rng, 0.6, 0.9), _u(rng, 0.35, 0.6))
            plan.move(press, down, 0.7).hold(hold).move(hover, up, 0.2).hold(rest)
            forces.append(round(force, 3))
        return plan, {"presses": len(forces), "target_force_n": forces}

    return make


def _drag_y(rng, duration, op, k):
    grip = 0.5
    x = _u(rng, -0.003, 0.003)
    y = -_u(rng, 0.012, 0.018)
    force = _u(rng, 2.0, 3.0)
    depth = press_depth_m(force, grip, op, k)
    plan = MotionPlan(start=(x, y, GROUND_Z_M + 0.005), grip=0.2).hold(_u(rng, 0.2, 0.4))
    plan.move((x, y, GROUND_Z_M - depth), _u(rng, 0.35, 0.5), grip).hold(_u(rng, 0.2, 0.3))
    strokes = 0
    side = 1.0
    speeds = []
    while plan.duration_s < duration - 0.6:
        target_y = side * _u(rng, 0.012, 0.02)
        dist = abs(target_y - plan.position[1])
        stroke_s = _u(rng, 0.5, 0.9)
        z = GROUND_Z_M - depth * _u(rng, 0.9, 1.1)
        plan.move((x + rng.normal(0.0, 0.001), target_y, z), stroke_s).hold(_u(rng, 0.15, 0.35))
        speeds.append(round(1.875 * dist / stroke_s, 4))
        strokes += 1
        side = -side
    plan.move(plan.position + [0.0, 0.0, depth + 0.005], 0.3, 0.2)
    return plan, {"strokes": strokes, "normal_force_n": round(force, 3), "peak_intent_speed_m_s": speeds}


def _shearing(rng, duration, op, k):
    grip = 0.5
    here = np.array([_u(rng, -0.005, 0.005), _u(rng, -0.005, 0.005), GROUND_Z_M + 0.005])
    plan = MotionPlan(start=here, grip=0.2).hold(_u(rng, 0.2, 0.4))
    angles = []
    while plan.duration_s < duration:
        base = math.atan2(-here[1], -here[0]) if np.hypot(here[0], here[1]) > 0.01 else None
        if base is None:  # a diagonal of the x–y axes, with some scatter
            angle = math.pi / 4 + math.pi / 2 * int(rng.integers(0, 4)) + rng.normal(0.0, 0.17)
        else:  # far from the centre: shear back toward it
            angle = base + rng.normal(0.0, 0.3)
        u = np.array([math.cos(angle), math.sin(angle), 0.0])
        force = _u(rng, 1.8, 3.0)
        depth = press_depth_m(force, grip, op, k)
        shear = _u(rng, 0.010, 0.016)  # intended sideways travel while pressing (m)
        touch = here.copy()
        touch[2] = GROUND_Z_M - 0.5 * depth
        into = here + shear * u
        into[2] = GROUND_Z_M - depth
        out = here + 1.4 * shear * u
        out[2] = GROUND_Z_M + _u(rng, 0.004, 0.006)
        # press down, then push diagonally (down and sideways): stick until the shear
        # force leaves the friction cone, then slip; lift off along the same diagonal
        plan.move(touch, _u(rng, 0.25, 0.35), grip).move(into, _u(rng, 0.45, 0.65)).hold(_u(rng, 0.1, 0.25))
        plan.move(out, _u(rng, 0.3, 0.4), 0.2).hold(_u(rng, 0.15, 0.3))
        here = out
        angles.append(round(math.degrees(angle) % 360.0, 1))
    return plan, {"shears": len(angles), "direction_deg": angles}


def _holding(rng, duration, op, k):
    grip = 0.7  # holding still: a firm grip
    base = np.array([_u(rng, -0.004, 0.004), _u(rng, -0.004, 0.004), GROUND_Z_M])
    force = _u(rng, 1.5, 3.0)
    depth = press_depth_m(force, grip, op, k)
    plan = MotionPlan(start=base + [0.0, 0.0, 0.005], grip=0.2).hold(_u(rng, 0.2, 0.4))
    plan.move(base - [0.0, 0.0, depth], _u(rng, 0.5, 0.7), grip)
    adjustments = 0
    while plan.duration_s < duration:
        drift = np.array([rng.normal(0.0, 4e-4), rng.normal(0.0, 4e-4), rng.normal(0.0, 1.2e-3)])
        plan.move(base - [0.0, 0.0, depth] + drift, _u(rng, 0.8, 1.6))
        adjustments += 1
    return plan, {"hold_force_n": round(force, 3), "adjustments": adjustments}


def _horizontal(speed_range_m_s: tuple[float, float], pause_s: tuple[float, float]):
    def make(rng, duration, op, k):
        z = GROUND_Z_M + 0.015
        plan = MotionPlan(start=(0.0, -0.02, z), grip=0.1).hold(_u(rng, 0.2, 0.4))
        speeds = []
        side = 1.0
        while plan.duration_s < duration:
            target = np.array([_u(rng, -0.012, 0.012), side * _u(rng, 0.015, 0.025),
                               z + rng.normal(0.0, 0.001)])
            dist = float(np.linalg.norm(target - plan.position))
            peak = _u(rng, *speed_range_m_s)
            plan.move(target, 1.875 * dist / peak).hold(_u(rng, *pause_s))  # peak = 1.875 A / D
            speeds.append(round(peak, 4))
            side = -side
        return plan, {"sweeps": len(speeds), "peak_speed_m_s": speeds}

    return make


DATASETS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("drag_max_stiffness_y",
             "drag along y on the stiff table, pressing 2-3 N: stick at each reversal, slip in between",
             10.0, _GROUND, _drag_y),
    Scenario("horizontal_movement_fast",
             "free-air sweeps in the horizontal x-y plane above the table, peak speed 150-220 mm/s",
             9.0, _GROUND, _horizontal((0.15, 0.22), (0.05, 0.15))),
    Scenario("horizontal_movement_slow",
             "free-air sweeps in the horizontal x-y plane above the table, peak speed 20-50 mm/s",
             12.0, _GROUND, _horizontal((0.02, 0.05), (0.1, 0.3))),
    Scenario("tap_and_hold_max_stiffness_z_fast",
             "quick presses down onto the table (normal z), each held about 1 s, then released",
             9.0, _GROUND, _tap_and_hold("fast")),
    Scenario("tap_and_hold_max_stiffness_z_slow",
             "slow presses down onto the table (normal z), each held about 1.6 s, slowly released",
             12.0, _GROUND, _tap_and_hold("slow")),
    Scenario("tapping_max_stiffness_yz",
             "tapping in turns on a block's top (normal z) and its side wall (normal y), about 0.6 s apart",
             11.0, _STEP, _tapping_yz),
    Scenario("tapping_max_stiffness_z",
             "tapping on the stiff table (normal z), one tap about every 0.6 s",
             10.0, _GROUND, _tapping_z),
    Scenario("holding",
             "pressing on the table and holding still (1.5-3 N) with slow drift and tremor",
             8.0, _GROUND, _holding),
    Scenario("shearing",
             "diagonal contact with the table: pressing down while pushing sideways along x-y diagonals",
             10.0, _GROUND, _shearing),
)}
