"""The public simulator API: names, lengths, determinism, errors, metadata."""

from __future__ import annotations

import json

import numpy as np
import pytest

import lefo
from lefo.errors import ConfigError, DataError
from lefo.sim import DATASETS, list_datasets, simulate, simulate_full

PAPER_DATASETS = {
    "drag_max_stiffness_y", "horizontal_movement_fast", "horizontal_movement_slow",
    "tap_and_hold_max_stiffness_z_fast", "tap_and_hold_max_stiffness_z_slow",
    "tapping_max_stiffness_yz", "tapping_max_stiffness_z",
}


def test_nine_named_datasets_with_descriptions():
    listed = list_datasets()
    names = [n for n, _ in listed]
    assert set(names) == PAPER_DATASETS | {"holding", "shearing"} and len(names) == 9
    assert all(isinstance(d, str) and 20 < len(d) < 120 and "\n" not in d for _, d in listed)
    assert lefo.list_datasets() == listed


def test_default_lengths_match_the_paper_archive():
    for name, scenario in DATASETS.items():
        assert 8.0 <= scenario.default_duration_s <= 12.0
        tr = simulate(name)
        assert 8000 <= len(tr) <= 12000, name
        assert tr.sample_rate_hz == 1000.0
        np.testing.assert_allclose(np.diff(tr.time), 1e-3)


def test_same_seed_same_trace_bit_for_bit_and_different_seed_differs():
    a = lefo.simulate("shearing", seed=7, duration=2.0)
    b = simulate("shearing", seed=7, duration=2.0)
    c = simulate("shearing", seed=8, duration=2.0)
    assert a.human.tobytes() == b.human.tobytes() and a.robot.tobytes() == b.robot.tobytes()
    assert a.params == b.params
    assert not np.array_equal(a.human, c.human)
    assert a.seed == 7 and a.name == "shearing"


def test_duration_sets_the_length():
    assert len(simulate("holding", duration=0.5)) == 500
    assert len(simulate("tapping_max_stiffness_z", duration=1.234)) == 1234


def test_unknown_name_lists_the_valid_ones():
    with pytest.raises(DataError) as err:
        simulate("taping")
    for name in DATASETS:
        assert name in str(err.value)


@pytest.mark.parametrize("duration", [0.0, -1.0, float("nan"), float("inf"), 1e6, "5", True])
def test_bad_duration(duration):
    with pytest.raises(ConfigError, match="duration"):
        simulate("holding", duration=duration)


@pytest.mark.parametrize("seed", [-1, 1.5, "0", None])
def test_bad_seed(seed):
    with pytest.raises(ConfigError, match="seed"):
        simulate("holding", seed=seed, duration=0.1)


def test_params_are_json_and_record_the_run():
    r = simulate_full("drag_max_stiffness_y", seed=2, duration=1.0)
    p = r.trace.params
    assert json.loads(json.dumps(p)) == json.loads(json.dumps(p, sort_keys=True))
    assert p["scenario"] == "drag_max_stiffness_y" and p["duration_s"] == 1.0
    assert p["contact"]["stiffness_n_per_m"] == pytest.approx(1200.0)
    assert p["contact"]["static_friction"] == 1.0 and p["contact"]["dynamic_friction"] == 0.7
    assert p["contact"]["viscosity_ns_per_m"] == 0.0
    assert p["link"]["forward"]["channel"]["seed"] == r.schedules.forward.seed
    assert p["stats"]["contact_fraction"] == pytest.approx(r.in_contact.mean())


def test_viscosity_adds_damping_force_in_contact():
    from lefo.sim import ContactParams

    base = simulate_full("drag_max_stiffness_y", seed=0, duration=3.0)
    visc = simulate_full("drag_max_stiffness_y", seed=0, duration=3.0,
                         contact=ContactParams(viscosity_ns_per_m=5.0))
    assert not np.array_equal(base.trace.robot[:, 6:9], visc.trace.robot[:, 6:9])
    free = ~visc.in_contact
    assert np.all(visc.trace.robot[free, 6:9] == 0.0)
