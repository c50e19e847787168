"""Controller configuration: TOML defaults, dotted overrides with types checked."""

import pytest

from aaubot.control.config import control_config, parse_assignments, parse_value
from aaubot.errors import ConfigError


def test_defaults_load_from_the_package():
    c = control_config()
    assert c["loop"]["period_s"] == 0.004  # the seed's 250 Hz
    assert c["supervisor"]["following_error_qc"] == 2000.0  # seed 7.5


def test_overrides_are_typed():
    c = control_config({"torso.r_cost": "200", "zmp_pi.enabled": "false",
                        "torso.q_cost": "[1, 2, 3, 4]", "zmp_pi.total_mass_kg": "70"})
    assert c["torso"]["r_cost"] == 200.0 and c["zmp_pi"]["enabled"] is False
    assert c["torso"]["q_cost"] == [1.0, 2.0, 3.0, 4.0] and c["zmp_pi"]["total_mass_kg"] == 70


@pytest.mark.parametrize("key, value, message", [
    ("torso.nope", "1", "unknown configuration key 'control.torso.nope'"),
    ("nope.x", "1", "unknown configuration section 'control.nope'"),
    ("torso.r_cost", "abc", "must be a number"),
    ("zmp_pi.enabled", "3", "true or false"),
    ("torso.q_cost", "[1, 2]", "list of 4"),
])
def test_bad_overrides_name_the_key(key, value, message):
    with pytest.raises(ConfigError, match=message):
        control_config({key: value})


def test_parse_helpers():
    assert parse_value("1e-3") == 1e-3 and parse_value("[1, 2]") == [1, 2]
    assert parse_value("position") == "position"
    assert parse_assignments(["a.b=1", "c = x"]) == {"a.b": "1", "c": "x"}
    with pytest.raises(ConfigError):
        parse_assignments(["novalue"])
