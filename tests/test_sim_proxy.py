"""The finger-proxy against planes and boxes: closed-form answers, friction state machine."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lefo.errors import ConfigError
from lefo.sim import Box, ContactParams, FingerProxy, Plane, Scene

FLOOR = Scene(planes=(Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0)),))
C = ContactParams()
K, EPS = C.stiffness_n_per_m, C.epsilon_m


def test_stiffness_is_fraction_of_device_max():
    assert K == pytest.approx(0.4 * 3000.0)


def test_free_air_proxy_is_the_goal_and_force_zero():
    p = FingerProxy(FLOOR, C, start_m=(0.0, 0.0, 0.01))
    f, n, _ = p.step(np.array([0.003, -0.002, 0.004]))
    assert n == 0 and np.all(f == 0.0)
    np.testing.assert_array_equal(p.proxy, [0.003, -0.002, 0.004])


def test_frictionless_plane_projects_the_goal():
    p = FingerProxy(FLOOR, ContactParams(static_friction=0.0, dynamic_friction=0.0), start_m=(0.0, 0.0, 0.01))
    f, n, _ = p.step(np.array([0.002, 0.001, -0.003]))
    assert n == 1
    np.testing.assert_allclose(p.proxy, [0.002, 0.001, EPS], atol=1e-15)
    np.testing.assert_allclose(f, [0.0, 0.0, K * (0.003 + EPS)], rtol=1e-12)
    # sliding: the proxy follows the goal's projection
    p.step(np.array([0.010, -0.004, -0.002]))
    np.testing.assert_allclose(p.proxy, [0.010, -0.004, EPS], atol=1e-15)


def test_stops_at_first_surface_along_the_path():
    # a goal deep below: the proxy lands where the segment crosses the plane, then slides
    p = FingerProxy(FLOOR, C, start_m=(0.0, 0.0, 0.002))
    f, n, slipping = p.step(np.array([0.0, 0.0, -0.002]))
    assert n == 1 and not slipping  # straight down: θ = 0 sticks
    np.testing.assert_allclose(p.proxy, [0.0, 0.0, EPS], atol=1e-15)


def test_friction_stick_slip_with_hysteresis():
    d = 0.002  # penetration (m)
    p = FingerProxy(FLOOR, C, start_m=(0.0, 0.0, 0.001))
    p.step(np.array([0.0, 0.0, -d]))
    # θ = atan(1/2) = 26.6° < 45°: sticks, proxy does not move
    f, _, slipping = p.step(np.array([0.001, 0.0, -d]))
    assert not slipping
    np.testing.assert_allclose(p.proxy[:2], [0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(f, K * np.array([-0.001, 0.0, d + EPS]), rtol=1e-9)
    # θ = atan(2.5/2) = 51° > atan(μs) = 45°: slips onto the dynamic radius μd·d
    f, _, slipping = p.step(np.array([0.0025, 0.0, -d]))
    assert slipping
    depth = d + EPS
    np.testing.assert_allclose(p.proxy[0], 0.0025 - C.dynamic_friction * depth, rtol=1e-9)
    np.testing.assert_allclose(-f[0] / f[2], C.dynamic_friction, rtol=1e-9)
    x_slip = p.proxy[0]
    # θ = 30°: between 0.6·atan(μd) = 21° and 45°: keeps slipping (hysteresis); inside μd·d, so it stays
    goal_x = x_slip + depth * math.tan(math.radians(30.0))
    _, _, slipping = p.step(np.array([goal_x, 0.0, -d]))
    assert slipping
    assert p.proxy[0] == pytest.approx(x_slip, abs=1e-15)
    # θ = 15° < 21°: sticks again
    _, _, slipping = p.step(np.array([x_slip + depth * math.tan(math.radians(15.0)), 0.0, -d]))
    assert not slipping
    # leaving contact resets the state to slipping (Chai3D)
    _, n, slipping = p.step(np.array([0.0, 0.0, 0.003]))
    assert n == 0 and slipping


def test_concave_corner_gives_two_and_three_constraints():
    wall_x = Plane((0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    wall_y = Plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    edge = Scene(planes=(FLOOR.planes[0], wall_x))
    p = FingerProxy(edge, ContactParams(static_friction=0.0, dynamic_friction=0.0), start_m=(0.01, 0.0, 0.01))
    _, n, _ = p.step(np.array([-0.002, 0.003, -0.001]))
    assert n == 2  # slides along the edge line x = z = ε toward the goal's y
    np.testing.assert_allclose(p.proxy, [EPS, 0.003, EPS], atol=1e-12)
    corner = Scene(planes=(FLOOR.planes[0], wall_x, wall_y))
    p = FingerProxy(corner, C, start_m=(0.01, 0.01, 0.01))
    _, n, _ = p.step(np.array([-0.002, -0.002, -0.001]))
    assert n == 3
    np.testing.assert_allclose(p.proxy, [EPS, EPS, EPS], atol=1e-12)


def test_box_top_side_and_wrapping_round_an_edge():
    box = Scene(boxes=(Box((-0.05, -0.05, -0.05), (0.05, 0.0, 0.0)),))  # top z = 0, wall y = 0
    frictionless = ContactParams(static_friction=0.0, dynamic_friction=0.0)
    p = FingerProxy(box, frictionless, start_m=(0.0, -0.01, 0.005))
    f, n, _ = p.step(np.array([0.0, -0.01, -0.002]))  # press on the top
    assert n == 1
    np.testing.assert_allclose(f, [0.0, 0.0, K * (0.002 + EPS)], rtol=1e-9)
    p = FingerProxy(box, frictionless, start_m=(0.0, 0.01, -0.02))
    f, n, _ = p.step(np.array([0.0, -0.003, -0.02]))  # press on the wall
    assert n == 1
    np.testing.assert_allclose(f, [0.0, K * (0.003 + EPS), 0.0], rtol=1e-9)
    # from above the top, the goal beyond the edge and below it (outside the box): the proxy
    # slides to the edge; a following step reaches the free goal
    p = FingerProxy(box, frictionless, start_m=(0.0, -0.002, 0.001))
    p.step(np.array([0.0, -0.002, -0.001]))
    goal = np.array([0.0, 0.004, -0.003])
    for _ in range(3):
        f, n, _ = p.step(goal)
    assert n == 0 and np.all(f == 0.0)
    np.testing.assert_array_equal(p.proxy, goal)


def test_scene_inside_and_bad_solids():
    box = Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    scene = Scene(planes=FLOOR.planes, boxes=(box,))
    assert scene.inside(np.array([[0.5, 0.5, 0.5], [0.0, 0.0, 0.1], [2.0, 2.0, -0.1]])).tolist() == [True, False, True]
    with pytest.raises(ConfigError):
        Box((0.0, 0.0, 0.0), (1.0, -1.0, 1.0))
    with pytest.raises(ConfigError):
        Plane((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    with pytest.raises(ConfigError):
        FingerProxy(FLOOR, C, start_m=(0.0, 0.0, -0.01))
    with pytest.raises(ConfigError):
        ContactParams(hysteresis=1.5)
