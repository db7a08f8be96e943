"""The method registry: one list of methods, each built with the run's window spec."""

from __future__ import annotations

import numpy as np
import pytest

from lefo import registry
from lefo.errors import ConfigError
from lefo.predictors.base import Predictor
from lefo.windows import WindowSpec

from conftest import smooth_trace


def test_every_paper_method_is_registered_once_in_table_order() -> None:
    assert registry.names() == ("lefo", "mse", "hold", "extrapolation", "kalman", "var",
                                "ridge-direct", "contact", "reach", "mirror", "lefo-direct", "mse-direct")
    assert registry.default_names() == registry.names()[:-2]  # the direct networks train on the spot
    assert registry.checkpoint_names() == ("lefo", "mse")
    assert registry.baseline_names() == ("hold", "extrapolation", "kalman", "var")
    assert registry.concealer_names("human") == ("ridge-direct", "contact", "mirror", "lefo-direct", "mse-direct")
    assert registry.concealer_names("robot") == ("ridge-direct", "reach", "lefo-direct", "mse-direct")
    assert all(registry.get(n).needs_checkpoint for n in registry.checkpoint_names())
    with pytest.raises(ConfigError, match="registered twice"):
        registry.register(registry.Method("hold", "again", registry.get("hold").build))


def test_unknown_names_are_refused_with_the_list() -> None:
    with pytest.raises(ConfigError, match="unknown method 'holdd'.*hold, extrapolation"):
        registry.get("holdd")
    with pytest.raises(ConfigError, match="unknown method 'nope'"):
        registry.parse_methods("hold,nope")
    assert registry.parse_methods("hold, var hold") == ("hold", "var")
    assert registry.parse_methods(None) == registry.names()
    assert registry.parse_methods(None, default=("hold",)) == ("hold",)


def test_one_sided_methods_refuse_the_other_side_and_concealers_default_to_window_20() -> None:
    with pytest.raises(ConfigError, match="runs on the human side only"):
        registry.build("contact", "robot")
    with pytest.raises(ConfigError, match="runs on the robot side only"):
        registry.build("reach", "human")
    assert registry.build("ridge-direct", "robot").spec.window == 20
    assert registry.build("ridge-direct", "robot", WindowSpec("robot", 12)).spec.window == 12  # the run's spec wins
    assert registry.build("hold", "robot").spec.window == WindowSpec("robot").window


@pytest.mark.parametrize("name", [n for n in registry.names() if len(registry.get(n).sides) == 2])
def test_each_method_takes_the_run_window_for_either_side(name: str) -> None:
    run = WindowSpec("human", window=20, leader_sees_next=False)
    pred = registry.build(name, "robot", run)
    assert isinstance(pred, Predictor) and pred.name == name
    assert pred.spec == WindowSpec("robot", 20, False)
    assert registry.build(name, "human", run).spec == run


def test_fit_fits_with_the_given_spec() -> None:
    trace = smooth_trace(1500)
    train, val, _ = trace.split()
    pred = registry.fit("kalman", "robot", train, val, WindowSpec("human", 15))
    assert pred.spec.window == 15 and pred.side == "robot" and hasattr(pred, "ratio_")
    out = pred.predict_series(trace)
    assert np.isnan(out[:15]).all() and np.isfinite(out[15:]).all()


def test_a_method_without_a_streaming_form_says_so() -> None:
    class Plain(Predictor):
        name = "plain"

        def fit(self, train, val=None):
            return self

        def predict_batch(self, human_win, robot_win):
            return robot_win[:, -1]

    with pytest.raises(ConfigError, match="method 'plain' .*no streaming form"):
        Plain(WindowSpec("human")).kernel()


def test_bad_specs_and_sides() -> None:
    with pytest.raises(ConfigError, match="side must be one of"):
        registry.build("hold", "left")
    with pytest.raises(ConfigError, match="must be a lefo.windows.WindowSpec"):
        registry.build("hold", "human", {"window": 3})
    with pytest.raises(ConfigError, match="non-empty word"):
        registry.Method("a b", "bad", registry.get("hold").build)
