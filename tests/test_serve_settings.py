"""``ServeSettings`` from a ``--config`` file: every loop setting is taken, checked, and the
robot reaches the planner with or without a file."""

import json

import pytest

from neuroplan.service.runtime.settings import ServeSettings


def test_loop_settings_come_from_the_config_file(tmp_path):
    cfg = tmp_path / "planner.json"
    values = {"tick_iterations": 7, "tick_s": 0.01, "plan_timeout_s": 2, "status_period_s": 0.5}
    cfg.write_text(json.dumps(values))
    s = ServeSettings().with_config_file(str(cfg))
    assert (s.tick_iterations, s.tick_s, s.plan_timeout_s, s.status_period_s) == (7, 0.01, 2, 0.5)


@pytest.mark.parametrize(
    "values, message",
    [
        ({"tick_iterations": 2.5}, "tick_iterations must be a positive integer, got 2.5"),
        ({"plan_timeout_s": True}, "plan_timeout_s must be a positive number, got True"),
        ({"status_period_s": -1}, "status_period_s must be a positive number, got -1"),
    ],
)
def test_a_bad_loop_setting_is_named(values, message):
    with pytest.raises(ValueError, match=message):
        ServeSettings().with_values(values)


def test_the_robot_reaches_the_planner_without_a_config_file():
    assert ServeSettings(robot="planar2").with_config_file(None).planner.robot == "planar2"
