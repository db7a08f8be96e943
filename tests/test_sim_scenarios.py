"""Each dataset looks like its name: measured on the simulated traces, two seeds each."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from lefo.sim import SimResult, simulate_full

SEEDS = (0, 1)


@lru_cache(maxsize=None)
def result(name: str, seed: int) -> SimResult:
    return simulate_full(name, seed=seed)


def contact_runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start index and length (samples) of every contact phase."""
    edges = np.diff(np.r_[0, mask.astype(np.int8), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return starts, ends - starts


@pytest.mark.parametrize("seed", SEEDS)
def test_tapping_z_taps_about_every_0_6_s(seed):
    r = result("tapping_max_stiffness_z", seed)
    starts, lengths = contact_runs(r.in_contact)
    taps = r.trace.params["plan"]["taps"]
    assert taps <= len(starts) <= 1.3 * taps  # one contact per tap, a rare bounce
    assert 0.5 <= np.median(np.diff(starts)) / 1000 <= 0.7
    assert 50 < np.median(lengths) < 250  # brief contacts (ms)
    assert 0.1 < r.in_contact.mean() < 0.4
    assert r.trace.robot[:, 8].max() > 2.0


@pytest.mark.parametrize("seed", SEEDS)
def test_tapping_yz_taps_both_faces(seed):
    r = result("tapping_max_stiffness_yz", seed)
    faces = r.trace.params["plan"]["tapped_face"]
    assert "y" in faces and "z" in faces
    f = r.trace.robot[:, 6:9]
    assert f[:, 1].max() > 2.0 and f[:, 2].max() > 2.0  # pushes from the wall (+y) and the top (+z)
    starts, _ = contact_runs(r.in_contact)
    assert 0.45 <= np.median(np.diff(starts)) / 1000 <= 0.75


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name,low,high", [("horizontal_movement_fast", 0.15, 0.25),
                                           ("horizontal_movement_slow", 0.02, 0.08)])
def test_horizontal_movement_speeds(name, low, high, seed):
    r = result(name, seed)
    speed = np.linalg.norm(r.trace.human[:, 3:6], axis=1)
    assert low <= np.quantile(speed, 0.99) <= high
    p = r.trace.human[:, 0:3]
    assert np.ptp(p[:, 2]) < 0.2 * np.ptp(p[:, 1]) and np.ptp(p[:, 1]) > 0.03  # horizontal sweeps
    assert not r.in_contact.any()


@pytest.mark.parametrize("seed", SEEDS)
def test_drag_moves_along_y_in_contact(seed):
    r = result("drag_max_stiffness_y", seed)
    assert r.in_contact.mean() > 0.9
    proxy = r.trace.robot[r.in_contact, 0:3]
    assert np.ptp(proxy[:, 1]) > 0.02 and np.ptp(proxy[:, 0]) < 0.25 * np.ptp(proxy[:, 1])
    assert 1.0 < np.median(r.trace.robot[r.in_contact, 8]) < 4.0


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name,low_s,high_s", [("tap_and_hold_max_stiffness_z_fast", 0.6, 1.3),
                                               ("tap_and_hold_max_stiffness_z_slow", 1.6, 3.0)])
def test_tap_and_hold_presses_and_holds(name, low_s, high_s, seed):
    r = result(name, seed)
    _, lengths = contact_runs(r.in_contact)
    holds = lengths[lengths > 300]
    assert len(holds) >= 3
    assert low_s <= np.median(holds) / 1000 <= high_s


@pytest.mark.parametrize("seed", SEEDS)
def test_holding_stays_put_in_contact(seed):
    r = result("holding", seed)
    assert r.in_contact.mean() > 0.85
    assert len(contact_runs(r.in_contact)[0]) <= 2
    assert r.trace.human[r.in_contact, 0:3].std(axis=0).max() < 1e-3
    assert 1.0 < np.median(r.trace.human[r.in_contact, 8]) < 3.5


@pytest.mark.parametrize("seed", SEEDS)
def test_shearing_pushes_sideways_along_diagonals(seed):
    r = result("shearing", seed)
    assert 0.4 < r.in_contact.mean() < 0.8
    f = r.trace.robot[r.in_contact, 6:9]
    fx, fy = np.abs(f[:, 0]).mean(), np.abs(f[:, 1]).mean()
    assert fx > 0.3 and fy > 0.3 and 0.5 < fx / fy < 2.0
