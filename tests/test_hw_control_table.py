"""Control tables as typed data (aer_robot.hardware.dynamixel): e-Manual addresses and defaults,
layout rules, lookups, and the motor figures sim/servos.py reads from them."""

from __future__ import annotations

import math

import pytest

from aer_robot.hardware.dynamixel.control_table import Access, Area, Family, Reg
from aer_robot.hardware.dynamixel.errors import ControlTableError
from aer_robot.hardware.dynamixel.models import (
    MODELS,
    MODELS_BY_NUMBER,
    model_by_number,
    servo_model,
)


def test_every_model_is_consistent() -> None:
    for m in MODELS.values():
        assert MODELS_BY_NUMBER[m.model_number] is m
        assert m[Reg.MODEL_NUMBER].default == m.model_number
        for r in m.registers:
            assert r.end <= m.table_size
            assert (r.area is Area.EEPROM) == (r.address < m.eeprom_end)
            if r.default is not None and r.access is Access.RW and not r.name.startswith(
                    "indirect_data"):
                assert r.check_static(r.default), (m.name, r.name)
        assert m.source.startswith("ROBOTIS-GIT/emanual")


@pytest.mark.parametrize(("model", "reg", "address", "size", "default"), [
    ("XM430-W350", Reg.TORQUE_ENABLE, 64, 1, 0),
    ("XM430-W350", Reg.RETURN_DELAY_TIME, 9, 1, 250),
    ("XM430-W350", Reg.OPERATING_MODE, 11, 1, 3),
    ("XM430-W350", Reg.CURRENT_LIMIT, 38, 2, 1193),
    ("XM430-W350", Reg.VELOCITY_LIMIT, 44, 4, 200),
    ("XM430-W350", Reg.SHUTDOWN, 63, 1, 52),
    ("XM430-W350", Reg.POSITION_P_GAIN, 84, 2, 800),
    ("XM430-W350", Reg.BUS_WATCHDOG, 98, 1, 0),
    ("XM430-W350", Reg.GOAL_POSITION, 116, 4, None),
    ("XM430-W350", Reg.PRESENT_POSITION, 132, 4, None),
    ("XM430-W350", Reg.PRESENT_TEMPERATURE, 146, 1, None),
    ("XL430-W250", Reg.POSITION_D_GAIN, 80, 2, 4000),
    ("XL430-W250", Reg.POSITION_P_GAIN, 84, 2, 640),
    ("XL430-W250", Reg.TEMPERATURE_LIMIT, 31, 1, 72),
    ("XL430-W250", Reg.PRESENT_LOAD, 126, 2, None),
    ("XL330-M288", Reg.CURRENT_LIMIT, 38, 2, 1750),
    ("XL330-M288", Reg.POSITION_P_GAIN, 84, 2, 400),
    ("XC330-M288", Reg.CURRENT_LIMIT, 38, 2, 2352),
    ("MX-28", Reg.P_GAIN, 28, 1, 32),
    ("MX-28", Reg.BAUD_RATE, 4, 1, 34),
    ("MX-28", Reg.GOAL_POSITION, 30, 2, None),
    ("AX-12A", Reg.CW_COMPLIANCE_SLOPE, 28, 1, 32),
    ("AX-12A", Reg.PUNCH, 48, 2, 32),
    ("AX-12A", Reg.BAUD_RATE, 4, 1, 1),
])
def test_emanual_addresses(model: str, reg: str, address: int, size: int,
                           default: int | None) -> None:
    r = servo_model(model)[reg]
    assert (r.address, r.size, r.default) == (address, size, default)


def test_model_differences() -> None:
    xl = servo_model("XL430-W250")
    assert not xl.has(Reg.GOAL_CURRENT) and not xl.has(Reg.CURRENT_LIMIT)
    assert xl.operating_modes == (1, 3, 4, 16)
    x330 = servo_model("XL330-M288")
    assert x330.indirect[0].data_start == 208 and x330.indirect[0].count == 20
    assert x330.current_unit_a == 1e-3 and max(x330.baud_table) == 6
    xm = servo_model("XM430-W350")
    assert [b.data_start for b in xm.indirect] == [224, 634]
    assert xm["indirect_address_1"].default == 224
    assert xm["indirect_address_29"].address == 578
    assert xm.fast_read_ok(45) and not xm.fast_read_ok(44)
    assert x330.fast_read_ok(46) and not x330.fast_read_ok(45)
    assert not servo_model("MX-28(2.0)").supports_fast_read
    assert servo_model("MX-28").family is Family.MX1
    assert servo_model("AX-12A").family is Family.AX


def test_baud_tables() -> None:
    xm = servo_model("XM430-W350")
    assert xm.baud_bps(3) == 1_000_000 and xm.baud_value(4_000_000) == 6
    ax = servo_model("AX-12A")
    assert ax.baud_bps(1) == 1_000_000
    assert ax.baud_bps(34) == 57143  # 2,000,000 / 35
    with pytest.raises(ControlTableError):
        xm.baud_value(123)


def test_register_codec() -> None:
    gp = servo_model("XM430-W350")[Reg.GOAL_POSITION]
    assert gp.encode(-2) == b"\xfe\xff\xff\xff"
    assert gp.decode(gp.encode(-2)) == -2
    assert gp.check_static(1_048_575) and not gp.check_static(1_048_576)


def test_lookups_with_suggestions() -> None:
    with pytest.raises(ControlTableError, match="did you mean 'XM430-W350'"):
        servo_model("XM430-W35")
    assert servo_model("ax-12") is servo_model("AX-12A")
    with pytest.raises(ControlTableError, match="did you mean 'goal_position'") as err:
        servo_model("XM430-W350").register("goal_positon")
    assert "Reg." not in str(err.value)  # the register's name, not the enum's repr
    assert model_by_number(1020).name == "XM430-W350"


def test_rehearsal_reads_the_device_motor_figures() -> None:
    """The motor figures live once, here; aer_robot.sim.servos hands out these very objects."""
    from aer_robot.sim.errors import SimError
    from aer_robot.sim.servos import REHEARSED_MODELS, SERVOS, servo_spec

    assert set(SERVOS) == set(REHEARSED_MODELS) and set(SERVOS) <= set(MODELS)
    for name in SERVOS:
        m = servo_model(name).motor
        assert servo_spec(name) is m
        assert m.back_emf_damping_nm_s_per_rad == m.stall_torque_nm / m.no_load_speed_rad_s
    assert servo_spec("XM430-W350").stall_torque_nm == 4.1
    assert math.isclose(servo_spec("XM430-W350").no_load_speed_rad_s, 46.0 * 2 * math.pi / 60)
    with pytest.raises(SimError, match="did you mean 'AX-12A'"):
        servo_spec("AX-12")


def test_thermal_model_trips_at_stall() -> None:
    for m in MODELS.values():
        limit = m[Reg.TEMPERATURE_LIMIT].default or 0
        p = m.motor.stall_current_a ** 2 * m.motor.resistance_ohm
        steady = m.thermal.ambient_c + p * m.thermal.thermal_resistance_k_per_w
        assert steady > limit  # a sustained stall must be able to trip overheating
