"""The kernel file: every registered concealer survives the round trip bit for bit (and conceals
the same afterwards), and every kind of damage or mismatch is a clear CheckpointError."""

from __future__ import annotations

import json

import numpy as np
import pytest
from safetensors import safe_open
from safetensors.numpy import save as st_save

from lefo import registry
from lefo.conceal.fitting import fit_on_loop
from lefo.conceal.loop import closed_loop_run, lossy_link
from lefo.conceal.kernel import hold_kernel
from lefo.errors import CheckpointError
from lefo.realtime.kernel_file import kernel_digest, load_kernel, save_kernel
from lefo.realtime.session_setup import closed_sides, in_process
from lefo.network.transport import TransportConfig
from lefo.sim import get_scenario
from lefo.sim.runner import loop_inputs


@pytest.fixture(scope="module")
def fit_run():
    return closed_loop_run("tapping_max_stiffness_z", None, seed=7, duration=2.0, loss="none")


def fitted(name, side, fit_run):
    return fit_on_loop(name if side in registry.get(name).sides else "hold", side, fit_run)


@pytest.mark.parametrize("name", [n for n in registry.names() if not registry.get(n).needs_checkpoint])
def test_every_fitted_method_round_trips_and_conceals_the_same(name, fit_run, tmp_path):
    kernels = {s: fitted(name, s, fit_run) for s in ("human", "robot")}
    loaded = {s: load_kernel(save_kernel(k, tmp_path / f"{s}.safetensors"), side=s, name=k.name)
              for s, k in kernels.items()}
    for s in kernels:
        a, b = kernels[s], loaded[s]
        assert (a.name, a.side, a.kind, a.window, a.sw_size, a.si_size) == (b.name, b.side, b.kind, b.window,
                                                                           b.sw_size, b.si_size)
        for f in ("ip", "fp", "wp", "st0"):
            assert getattr(a, f).dtype == getattr(b, f).dtype
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    # both sides concealing a lossy closed loop with the loaded kernels: the same rows as the originals
    inputs = loop_inputs(get_scenario("tapping_max_stiffness_z"), 1, 1.0,
                         link=lossy_link("gilbert_elliott", 0.2, 5.0))
    arrival = {"forward": inputs.schedules.forward_arrival, "backward": inputs.schedules.backward_arrival}
    init = closed_sides(inputs, np.zeros(9), {s: hold_kernel(s) for s in kernels}, TransportConfig())["human"]
    init.tick(0)
    runs = [in_process(closed_sides(inputs, init.rows_tx[0], ks, TransportConfig.parse("ack:keepalive_ms=1")), arrival)
            for ks in (kernels, loaded)]
    assert (runs[0]["human"].state != 0).any()
    for s in kernels:
        np.testing.assert_array_equal(runs[0][s].used, runs[1][s].used)


def _rewrite(path, meta_edit=None, arrays_edit=None):
    with safe_open(str(path), framework="numpy") as fh:
        meta = dict(fh.metadata())
        arrays = {k: fh.get_tensor(k) for k in fh.keys()}
    if meta_edit:
        meta_edit(meta)
    if arrays_edit:
        arrays_edit(arrays)
    path.write_bytes(st_save(arrays, metadata=meta))


def test_a_damaged_or_mismatched_kernel_file_is_a_clear_error(tmp_path):
    path = save_kernel(hold_kernel("robot", np.zeros(9), np.ones(9)), tmp_path / "k.safetensors")
    good = path.read_bytes()

    def expect(match, **kw):
        with pytest.raises(CheckpointError, match=match):
            load_kernel(path, **kw)
        path.write_bytes(good)

    expect("conceals for the robot side; this endpoint is the human side", side="human")
    expect("holds method 'hold'; this endpoint was configured for 'var'", name="var")
    path.write_bytes(good[:40])
    expect("not a readable safetensors file")
    (tmp_path / "missing.safetensors").unlink(missing_ok=True)
    with pytest.raises(CheckpointError, match="cannot be read"):
        load_kernel(tmp_path / "missing.safetensors")
    _rewrite(path, arrays_edit=lambda a: a["fp"].__setitem__(0, 5.0))
    expect("digest does not match")
    _rewrite(path, meta_edit=lambda m: m.update(format="lefo-lean"))
    expect("format 'lefo-lean', expected 'lefo-kernel'")
    _rewrite(path, meta_edit=lambda m: m.update(format_version="1"))
    expect("format version '1'")
    _rewrite(path, meta_edit=lambda m: m.pop("window"))
    expect("lacks window")
    _rewrite(path, meta_edit=lambda m: m.update(window="ten"))
    expect("must be integers")
    _rewrite(path, arrays_edit=lambda a: a.update(ip=a["ip"].astype(np.int32)))
    expect("array ip must be 1-D int64")

    def unknown_kind(meta):  # a consistent digest: only the kind is wrong
        meta["kind"] = "99"
        info = {"name": meta["name"], "side": meta["side"], **{k: int(meta[k]) for k in
                                                                ("kind", "window", "sw_size", "si_size")}}
        with safe_open(str(path), framework="numpy") as fh:
            meta["digest"] = kernel_digest(info, {k: fh.get_tensor(k) for k in fh.keys()})

    _rewrite(path, meta_edit=unknown_kind)
    expect("kind 99 is not one this lefo runs")
    assert json.loads(json.dumps(str(load_kernel(path))))  # the good file still loads
