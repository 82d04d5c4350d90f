"""Configuration of the monitoring points and the delayed heave: parsing, range checks, errors, defaults."""
import math

import pytest

from seapath import config as config_mod
from seapath.config import ConfigError, from_dict, motion_config

ROOT = config_mod.CONFIG_DIR.parent


def test_monitoring_points_and_heave_keys_reach_the_motion_config():
    cfg = from_dict({"vessel": {"lever_arm_imu_to_cg_m": [1.0, 0.0, 2.0]},
                     "heave": {"delayed_heave_delay_s": 120, "divergence_limit_m": 0.3, "auto": True},
                     "imu": {"accel_vrw_m_per_s_per_sqrt_h": 0.03},
                     "monitoring_point": [{"name": "transducer", "lever_arm_imu_to_point_m": [-12, 15, 5.5]},
                                          {"name": "crane_tip", "lever_arm_imu_to_point_m": [20, 0, -30]}]})
    mc = motion_config(cfg)
    assert mc.points == (("cg", (1.0, 0.0, 2.0)), ("transducer", (-12.0, 15.0, 5.5)), ("crane_tip", (20.0, 0.0, -30.0)))
    assert mc.delay_s == 120.0 and mc.divergence_limit_m == 0.3 and mc.auto
    assert mc.accel_vrw_mps_sqrt_s == pytest.approx(0.03 / 60.0)


def test_a_single_table_is_one_point():
    cfg = from_dict({"monitoring_point": {"name": "mp1", "lever_arm_imu_to_point_m": [0, 0, 1]}})
    assert [p.name for p in cfg.monitoring_point] == ["mp1"]


@pytest.mark.parametrize("points, words", [
    ([{"name": f"p{i}"} for i in range(5)], "at most 4"),
    ([{"name": "a"}, {"name": "a"}], "distinct"),
    ([{"name": "cg"}], "not cg, imu"),
    ([{"name": ""}], "starting with a letter"),
    ([{"name": "2nd"}], "starting with a letter"),
    ([{"name": "a-b"}], "letters, digits and _"),
    ([{"name": "a", "lever_arm_m": [0, 0, 0]}], "lever_arm_m: unknown key"),
    ([{"name": "a", "lever_arm_imu_to_point_m": [0, 0]}], "list of 3 numbers"),
    ([{"name": "a", "lever_arm_imu_to_point_m": [0, 0, 500]}], "[-200.0, 200.0]"),
])
def test_bad_monitoring_points_name_the_section_and_key(points, words):
    with pytest.raises(ConfigError) as e:
        from_dict({"monitoring_point": points})
    assert "monitoring_point" in str(e.value) and words in str(e.value)


@pytest.mark.parametrize("key, value", [("delayed_heave_delay_s", 30.0), ("delayed_heave_delay_s", 1000.0),
                                        ("divergence_limit_m", 0.0), ("divergence_limit_m", math.inf)])
def test_heave_keys_are_range_checked(key, value):
    with pytest.raises(ConfigError, match=rf"\[heave\] {key}"):
        from_dict({"heave": {key: value}})


def test_shipped_default_file_is_the_generated_one_and_loads():
    text = (ROOT / "config" / "seapath.toml").read_text(encoding="utf-8")
    assert text.strip() == config_mod.default_toml().strip()
    assert "# [[monitoring_point]]" in text
    cfg = config_mod.load(ROOT / "config" / "seapath.toml")
    assert cfg.monitoring_point == () and cfg.heave.delayed_heave_delay_s == 150.0
