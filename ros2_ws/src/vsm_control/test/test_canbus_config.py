"""config/can_bus.yaml and the EDS files: what they must contain, and clear errors when not."""
from __future__ import annotations

import copy
from pathlib import Path

import canopen
import pytest
import yaml

from vsm_control.canbus.config import BusConfigError, default_config_path, load_bus_config, parse_bus_config


@pytest.fixture(scope="module")
def raw():
    return yaml.safe_load(default_config_path().read_text())


def _parse(raw):
    return parse_bus_config(raw, base_dir=default_config_path().parent)


def test_rig_configuration():
    cfg = load_bus_config()
    assert cfg.bitrate == 1_000_000 and cfg.cycle_period == pytest.approx(0.002)
    assert [d.node_id for d in cfg.vsm_drives] == [1, 2, 3]
    assert [d.leg for d in cfg.vsm_drives] == [0, 1, 2]
    assert [d.name for d in cfg.load_drives] == ["load_leg_1", "load_leg_2"]
    assert len(cfg.measuring_module.channels) == 7
    for dev in cfg.devices:
        od = canopen.import_od(str(dev.eds), dev.node_id)        # valid for canopen
        assert od[0x1018][1].default == dev.vendor_id
        assert od[0x1018][2].default == dev.product_code
        for pdo in dev.rpdos + dev.tpdos:
            assert pdo.dlc <= 8


def test_eds_device_profiles():
    cfg = load_bus_config()
    drive = canopen.import_od(str(cfg.device("vsm_leg_1").eds), 1)
    assert drive[0x1000].default & 0xFFFF == 402                # CiA 402 device profile
    assert drive[0x6502].default & (1 << 7) and drive[0x6502].default & (1 << 9)   # CSP and CST
    assert drive[0x1400][1].default == 0x201                     # $NODEID resolved
    module = canopen.import_od(str(cfg.measuring_module.eds), 10)
    assert module[0x1000].default & 0xFFFF == 404                # CiA 404 device profile
    assert module[0x7130][7].pdo_mappable


@pytest.mark.parametrize("mutate, message", [
    (lambda r: r["devices"][1].__setitem__("node_id", 1), "duplicate node ids"),
    (lambda r: r["devices"][0].__setitem__("node_id", 0), "node id must be 1..127"),
    (lambda r: r["devices"][0].__setitem__("role", "gripper"), "unknown role"),
    (lambda r: r["devices"][0].__setitem__("eds", "eds/missing.eds"), "EDS file .* not found"),
    (lambda r: r["pdo_profiles"]["vsm_drive"]["tpdo"][0]["map"].append([0x6064, 0, 32]), "80 bits mapped"),
    (lambda r: r["pdo_profiles"]["vsm_drive"]["tpdo"][0].__setitem__("map", [[0x6041, 0, 12]]), "byte-aligned"),
    (lambda r: r["pdo_profiles"]["vsm_drive"]["rpdo"][0].__setitem__("cob_base", 0x180), "already used"),
    (lambda r: r["devices"].pop(2), "3 VSM drives"),
    (lambda r: r["bus"].__setitem__("cycle_period", -0.002), "bus.cycle_period: must be > 0"),
    (lambda r: r["heartbeat"].__setitem__("consumer_timeout", 0.01), "consumer_timeout must exceed"),
    (lambda r: r["devices"][5]["channels"].pop(0), "expected 3 channel"),
])
def test_inconsistent_configurations_are_refused_with_the_reason(raw, mutate, message):
    bad = copy.deepcopy(raw)
    mutate(bad)
    with pytest.raises(BusConfigError, match=message):
        _parse(bad)


def test_overrides_are_validated_too():
    cfg = load_bus_config()
    assert cfg.with_overrides(channel="can0", interface="socketcan").interface == "socketcan"
    with pytest.raises(BusConfigError):
        cfg.with_overrides(wake_margin_min=0.002)


def test_missing_file_is_a_clear_error(tmp_path: Path):
    with pytest.raises(BusConfigError, match="cannot read bus configuration"):
        load_bus_config(tmp_path / "nope.yaml")


def test_cycle_mlockall_must_be_a_flag(raw):
    raw = copy.deepcopy(raw)                                   # the fixture is shared by the module
    assert _parse(raw).mlockall is False                       # config/can_bus.yaml: off
    raw["cycle"]["mlockall"] = True
    assert _parse(raw).mlockall is True
    for bad in ("yes", 1, None):
        raw["cycle"]["mlockall"] = bad
        with pytest.raises(BusConfigError, match="cycle.mlockall must be true or false"):
            _parse(raw)
