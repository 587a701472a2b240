"""Homing configuration without a bus: config/can_bus.yaml's homing section and per-device switches,
the EDS objects of homing, the search distance refused when it could overload a spring (the ankle
held: the spring deflects by the travel, vsm_control.driver.homing). Units: m, m/s, N."""
from __future__ import annotations

import copy
from dataclasses import replace

import pytest

from vsm_control.canbus import cia402
from vsm_control.canbus.config import BusConfigError, default_config_path, load_bus_config, parse_bus_config
from vsm_control.canbus.config import object_dictionary
from vsm_control.config import load_yaml
from vsm_control.driver.homing import check_search_distance
from vsm_control.driver.safety import load_safety_limits


def _parse(raw):
    return parse_bus_config(raw, base_dir=default_config_path().parent)


def test_the_homing_section_and_the_switches_of_the_drives():
    cfg = load_bus_config()
    hm = cfg.homing
    assert hm.method == cia402.HOMING_POSITIVE_SWITCH and hm.position_sensing == "incremental" and hm.on_activate
    assert 0.0 < hm.speed_zero < hm.speed_switch and hm.search_distance == 0.008
    assert [d.switch_position for d in cfg.drives] == [0.301, 0.301, 0.301, 0.281, 0.281]
    assert all(d.incremental for d in cfg.drives) and not cfg.measuring_module.incremental
    od = object_dictionary(cfg.drives[0].eds, 1)
    for index in (cia402.HOMING_METHOD, cia402.HOME_OFFSET, cia402.HOMING_ACCELERATION):
        assert index in od
    assert od[cia402.HOMING_SPEEDS][cia402.HOMING_SPEED_SWITCH].default > 0
    assert od[cia402.SUPPORTED_DRIVE_MODES].default & cia402.SUPPORTED_MODE_BIT[cia402.MODE_HOMING]


def test_bad_homing_configuration_is_refused_with_the_field():
    base = load_yaml(default_config_path())
    for change, message in ((lambda r: r["homing"].update(method=35), "homing.method: 35 not supported"),
                            (lambda r: r["homing"].update(position_sensing="optical"), "position_sensing must be"),
                            (lambda r: r["homing"].pop("search_distance"), "search_distance"),
                            (lambda r: r["devices"][2].pop("homing"), "vsm_leg_3: an incremental drive needs"),
                            (lambda r: r.pop("homing"), "homing")):
        raw = copy.deepcopy(base)
        change(raw)
        with pytest.raises(BusConfigError, match=message):
            _parse(raw)
    raw = copy.deepcopy(base)
    raw["devices"][3]["homing"] = {"position_sensing": "absolute"}        # one absolute drive
    cfg = _parse(raw)
    assert [d.incremental for d in cfg.drives] == [True, True, True, False, True]


def test_a_search_distance_that_could_overload_a_spring_is_refused():
    cfg, limits = load_bus_config(), load_safety_limits()
    check_search_distance(cfg.homing, limits)                       # 8 mm: about 170 N at most
    law = limits.params.laws[0]
    assert max(abs(law.force(0.008)), abs(law.force(-0.008))) < limits.homing_max_force
    for s, message in ((0.011, "would deflect leg 1's spring to"), (0.0145, "not below leg 1's spring stroke")):
        with pytest.raises(ValueError, match=message):
            check_search_distance(replace(cfg.homing, search_distance=s), limits)
