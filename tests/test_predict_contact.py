"""contact: RLS recovers a known spring, the rendering against an independent geometry, the
gates, and the information boundary."""

import math

import numpy as np
import pytest

import lefo
from lefo.conceal import k_contact
from lefo.conceal.kernel import CONTACT, ENVELOPE
from lefo.errors import ConfigError
from lefo.predictors.contact import ContactModel
from lefo.windows import WindowSpec

from _conceal_driver import bursts, hidden_perturbed, receive

H = 12


@pytest.fixture(scope="module")
def parts():
    return lefo.simulate("tapping_max_stiffness_z", seed=0, duration=5.0).split()


@pytest.fixture(scope="module")
def fitted(parts):
    train, val, _ = parts
    return ContactModel(WindowSpec("human", 20), horizons=H).fit(train, val)


def spring_stream(k=1200.0, b=3.0, lag=1, surface=-0.015, n=3000):
    """Hand oscillating into the plane z = surface (normal +z); robot rows of a spring–damper."""
    t = np.arange(n) / 1000.0
    own = np.zeros((n, 9))
    own[:, 0] = 0.002 * np.sin(2 * math.pi * 0.3 * t)
    own[:, 2] = surface + 0.003 * np.sin(2 * math.pi * 2.0 * t)
    own[:, 3] = 0.002 * 2 * math.pi * 0.3 * np.cos(2 * math.pi * 0.3 * t)
    own[:, 5] = 0.003 * 2 * math.pi * 2.0 * np.cos(2 * math.pi * 2.0 * t)
    g = np.roll(own, lag, axis=0)
    rem = np.zeros((n, 9))
    rem[:, 0:3] = g[:, 0:3]
    inside = g[:, 2] < surface
    rem[inside, 2] = surface
    rem[:, 3:6] = g[:, 3:6]
    rem[inside, 5] = 0.0
    rem[inside, 8] = k * (surface - g[inside, 2]) + b * (-g[inside, 5])
    return own, rem


def test_rls_recovers_a_known_spring(fitted):
    kern = fitted.kernel()
    own, rem = spring_stream(lag=int(kern.ip[0]))
    st = kern.st0.copy()
    k_contact.contact_reset(kern.fp, st)
    for j in range(len(rem)):
        k_contact.contact_observe(kern.ip, kern.fp, st, own, rem, j, j)
    assert st[18] == 2 and st[19] == 1.0  # axis z, outward +z
    assert st[0] == pytest.approx(1200.0, rel=1e-3)
    assert st[1] == pytest.approx(3.0, rel=2e-2)
    assert st[6] == pytest.approx(-0.015, abs=1e-6)
    assert k_contact.contact_confident(kern.ip, kern.fp, st)


def reference_render(c0, c1, c2, axis, sign, k, b, mu, fmax, p_ref, g, v):
    """Independent rendering: plane n·x = s c0 / N, projection, friction cone, clamp."""
    e = np.eye(3)
    bb, cc = (axis + 1) % 3, (axis + 2) % 3
    n = sign * (e[axis] - c1 * e[bb] - c2 * e[cc])
    n /= np.linalg.norm(n)
    point = c0 * e[axis]  # a point of the plane
    dist = n @ (g - point)
    if dist >= 0:
        return g.copy(), np.zeros(3)
    depth = -dist
    tang = (p_ref - g) - n * (n @ (p_ref - g))
    if np.linalg.norm(tang) > mu * depth:
        tang *= mu * depth / np.linalg.norm(tang)
    proxy = g + depth * n + tang
    force = k * (proxy - g) + b * (-(n @ v)) * n
    if np.linalg.norm(force) > fmax:
        force *= fmax / np.linalg.norm(force)
    return proxy, force


def test_rendering_matches_an_independent_geometry(fitted):
    fp = fitted.kernel().fp
    rng = np.random.default_rng(0)
    st = np.zeros(k_contact.ST_SIZE)
    out = np.zeros(9)
    touched = 0
    for _ in range(300):
        axis, sign = int(rng.integers(3)), float(rng.choice([-1.0, 1.0]))
        c0, c1, c2 = rng.normal(scale=0.01), rng.normal(scale=0.3), rng.normal(scale=0.3)
        k, b, mu = rng.uniform(200, 2000), rng.uniform(0, 10), rng.uniform(0.1, 1.0)
        st[0], st[1], st[6], st[7], st[8], st[18], st[19], st[20] = k, b, c0, c1, c2, axis, sign, mu
        g, v, p_ref = rng.normal(scale=0.01, size=3), rng.normal(scale=0.1, size=3), rng.normal(scale=0.01, size=3)
        k_contact.contact_render(fp, st, p_ref, *g, *v, out)
        proxy, force = reference_render(c0, c1, c2, axis, sign, k, b, mu, fp[ENVELOPE + 4], p_ref, g, v)
        np.testing.assert_allclose(out[0:3], proxy, atol=1e-12)
        np.testing.assert_allclose(out[6:9], force, rtol=1e-9, atol=1e-9)
        touched += bool(np.any(force))
    assert 50 < touched < 250


def test_tapping_force_far_below_hold_and_boundary_respected(fitted, parts):
    test = parts[2]
    own, rem = test.human, test.robot
    lost = bursts(len(test), 20, 70)
    kern = fitted.kernel()
    assert kern.kind == CONTACT
    used = receive(kern, own, rem, lost)
    last = np.maximum.accumulate(np.where(~lost, np.arange(len(lost)), 0))
    err = ((used - rem)[lost, 6:9] ** 2).sum()
    hold = ((rem[last] - rem)[lost, 6:9] ** 2).sum()
    assert err < 0.5 * hold
    own2, rem2 = hidden_perturbed(own, rem, lost, True, np.random.default_rng(0))
    np.testing.assert_array_equal(receive(kern, own2, rem2, lost)[lost], used[lost])


def test_blend_is_never_worse_than_its_fallback_on_validation(fitted):
    assert fitted.val_confident_ > 0.3
    assert np.all((fitted.beta_c_ >= 0) & (fitted.beta_d_ >= 0) & (fitted.beta_c_ + fitted.beta_d_ <= 1 + 1e-12))
    assert fitted.beta_c_[5:, 8].mean() > 0.6  # on tapping the model carries the normal force at long horizons


def test_robot_side_is_refused():
    with pytest.raises(ConfigError, match="human side only"):
        ContactModel(WindowSpec("robot", 20))
    with pytest.raises(ConfigError, match="unknown parameters"):
        ContactModel(WindowSpec("human", 20), stiffness=3)
