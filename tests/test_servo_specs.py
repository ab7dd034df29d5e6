"""The servos of the humanoids people bring (issue 12.8): each new model's control table and
motor figures against its ROBOTIS e-Manual page (hand-typed here from the page named), a
real-SDK ping / read / write round trip with the emulated bus on a pseudo-terminal, the
tension mapping of its gain registers, the rehearsal's acceptance and a short performance
of a two-joint rig of it (thesis 6.2.2: the body's limits are the servos' figures)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import dynamixel_sdk as sdk
import numpy as np
import pytest

from aer_robot.clocks import LockstepClock
from aer_robot.hardware.client import Bus
from aer_robot.hardware.dynamixel.control_table import (
    HW_OVERHEATING,
    RPM_TO_RAD_S,
    Access,
    Family,
    Reg,
)
from aer_robot.hardware.dynamixel.firmware import (
    ax_stiffness_nm_per_rad,
    mx1_stiffness_nm_per_rad,
    x_stiffness_nm_per_rad,
    xl320_error_bits,
    xl320_shutdown_mask,
)
from aer_robot.hardware.dynamixel.layout import servo_layout
from aer_robot.hardware.dynamixel.models import MODELS, model_by_number, servo_model
from aer_robot.hardware.emulator import BusHandle, ServoConfig, emulated_bus
from aer_robot.hardware.guardian import off_table_ids, torque_off_broadcast, torque_off_packets
from aer_robot.hardware.mapping import JointDrive, map_to_registers
from aer_robot.hardware.perform import perform, plan_without_solver
from aer_robot.hardware.robot import load_robot_hardware
from aer_robot.hardware.telemetry import read_log
from aer_robot.hardware.testing import (
    TEST_REPLY_TIMEOUT_S,
    TEST_WATCHDOG_S,
    emulated_bus_options,
    write_rig,
)
from aer_robot.sim.errors import SimError
from aer_robot.sim.servos import REHEARSED_MODELS, joint_servo_models, servo_spec

NEW_MODELS = ("XM540-W270", "XM540-W150", "XH430-W350", "XH430-W210", "XH540-W270",
              "MX-64(2.0)", "MX-106(2.0)", "MX-64", "MX-106", "AX-18A", "XL-320")
BAUD = 1_000_000

# ---------------------------------------------------------------------------------------
# Facts, hand-typed from the e-Manual (ROBOTIS-GIT/emanual)
# ---------------------------------------------------------------------------------------

#: model -> (page, model number, protocol, {register: (address, size, access, default)})
TABLES: dict[str, tuple[str, int, int, dict[str, tuple[int, int, str, int | None]]]] = {
    "XM540-W270": ("docs/en/dxl/x/xm540-w270.md", 1120, 2, {
        "current_limit": (38, 2, "RW", 2047), "velocity_limit": (44, 4, "RW", 128),
        "external_port_mode_1": (56, 1, "RW", 3), "startup_configuration": (60, 1, "RW", 0),
        "shutdown": (63, 1, "RW", 52), "position_p_gain": (84, 2, "RW", 800),
        "bus_watchdog": (98, 1, "RW", 0), "goal_position": (116, 4, "RW", None),
        "present_current": (126, 2, "R", None), "backup_ready": (147, 1, "R", 0),
        "external_port_data_3": (156, 2, "RW", 0), "indirect_address_1": (168, 2, "RW", 224)}),
    "XM540-W150": ("docs/en/dxl/x/xm540-w150.md", 1130, 2, {
        "drive_mode": (10, 1, "RW", 0), "current_limit": (38, 2, "RW", 2047),
        "velocity_limit": (44, 4, "RW", 230), "external_port_mode_3": (58, 1, "RW", 3),
        "position_p_gain": (84, 2, "RW", 800), "bus_watchdog": (98, 1, "RW", 0),
        "present_temperature": (146, 1, "R", None)}),
    "XH430-W350": ("docs/en/dxl/x/xh430-w350.md", 1000, 2, {
        "current_limit": (38, 2, "RW", 648), "velocity_limit": (44, 4, "RW", 130),
        "startup_configuration": (60, 1, "RW", 0), "position_p_gain": (84, 2, "RW", 900),
        "velocity_i_gain": (76, 2, "RW", 1920), "goal_current": (102, 2, "RW", None),
        "backup_ready": (147, 1, "R", 0)}),
    "XH430-W210": ("docs/en/dxl/x/xh430-w210.md", 1010, 2, {
        "current_limit": (38, 2, "RW", 648), "acceleration_limit": (40, 4, "RW", 32767),
        "velocity_limit": (44, 4, "RW", 360), "position_p_gain": (84, 2, "RW", 900)}),
    "XH540-W270": ("docs/en/dxl/x/xh540-w270.md", 1100, 2, {
        "current_limit": (38, 2, "RW", 2047), "velocity_limit": (44, 4, "RW", 167),
        "external_port_mode_2": (57, 1, "RW", 3), "position_p_gain": (84, 2, "RW", 800),
        "external_port_data_1": (152, 2, "RW", 0)}),
    "MX-64(2.0)": ("docs/en/dxl/mx/mx-64-2.md", 311, 2, {
        "current_limit": (38, 2, "RW", 1941), "acceleration_limit": (40, 4, "RW", 32767),
        "velocity_limit": (44, 4, "RW", 435), "shutdown": (63, 1, "RW", 52),
        "position_p_gain": (84, 2, "RW", 850), "bus_watchdog": (98, 1, "RW", 0),
        "present_current": (126, 2, "R", None), "indirect_data_29": (634, 1, "RW", 0)}),
    "MX-106(2.0)": ("docs/en/dxl/mx/mx-106-2.md", 321, 2, {
        "current_limit": (38, 2, "RW", 2047), "acceleration_limit": (40, 4, "RW", 32767),
        "velocity_limit": (44, 4, "RW", 360), "position_p_gain": (84, 2, "RW", 850)}),
    "MX-64": ("docs/en/dxl/mx/mx-64.md", 310, 1, {
        "baud_rate": (4, 1, "RW", 34), "ccw_angle_limit": (8, 2, "RW", 4095),
        "temperature_limit": (11, 1, "RW", 80), "max_voltage_limit": (13, 1, "RW", 240),
        "multi_turn_offset": (20, 2, "RW", 0), "d_gain": (26, 1, "RW", 0),
        "i_gain": (27, 1, "RW", 0), "p_gain": (28, 1, "RW", 32),
        "goal_position": (30, 2, "RW", None), "realtime_tick": (50, 2, "R", 0),
        "current": (68, 2, "RW", 0), "torque_ctrl_mode_enable": (70, 1, "RW", 0),
        "goal_torque": (71, 2, "RW", 0), "goal_acceleration": (73, 1, "RW", 0)}),
    "MX-106": ("docs/en/dxl/mx/mx-106.md", 320, 1, {
        "drive_mode": (10, 1, "RW", 0), "max_voltage_limit": (13, 1, "RW", 160),
        "p_gain": (28, 1, "RW", 32), "current": (68, 2, "RW", 0),
        "goal_torque": (71, 2, "RW", 0)}),
    "AX-18A": ("docs/en/dxl/ax/ax-18a.md", 18, 1, {
        "baud_rate": (4, 1, "RW", 1), "temperature_limit": (11, 1, "RW", 75),
        "max_voltage_limit": (13, 1, "RW", 140), "max_torque": (14, 2, "RW", 983),
        "cw_compliance_margin": (26, 1, "RW", 1), "ccw_compliance_slope": (29, 1, "RW", 32),
        "goal_position": (30, 2, "RW", None), "lock": (47, 1, "RW", 0),
        "punch": (48, 2, "RW", 32)}),
    "XL-320": ("docs/en/dxl/x/xl320.md", 350, 2, {
        "baud_rate": (4, 1, "RW", 3), "ccw_angle_limit": (8, 2, "RW", 1023),
        "control_mode": (11, 1, "RW", 2), "temperature_limit": (12, 1, "RW", 65),
        "min_voltage_limit": (13, 1, "RW", 60), "max_voltage_limit": (14, 1, "RW", 90),
        "max_torque": (15, 2, "RW", 1023), "status_return_level": (17, 1, "RW", 2),
        "shutdown": (18, 1, "RW", 3), "torque_enable": (24, 1, "RW", 0),
        "led": (25, 1, "RW", 0), "d_gain": (27, 1, "RW", 0), "i_gain": (28, 1, "RW", 0),
        "p_gain": (29, 1, "RW", 32), "goal_position": (30, 2, "RW", None),
        "moving_speed": (32, 2, "RW", None), "torque_limit": (35, 2, "RW", None),
        "present_position": (37, 2, "R", None), "present_speed": (39, 2, "R", None),
        "present_load": (41, 2, "R", None), "present_voltage": (45, 1, "R", None),
        "present_temperature": (46, 1, "R", None),
        "registered_instruction": (47, 1, "R", 0), "moving": (49, 1, "R", 0),
        "hardware_error_status": (50, 1, "R", 0), "punch": (51, 2, "RW", 32)}),
}

#: model -> (page, stall torque N.m, stall current A, no-load rpm, at volts, gear ratio)
MOTORS: dict[str, tuple[str, float, float, float, float, float]] = {
    "XM540-W270": ("_data/dxl_x_info.yml xm540-w270", 10.6, 4.4, 30, 12.0, 272.5),
    "XM540-W150": ("_data/dxl_x_info.yml xm540-w150", 7.3, 4.4, 53, 12.0, 152.3),
    "XH430-W350": ("_data/dxl_x_info.yml xh430-w350", 3.4, 1.3, 30, 12.0, 353.5),
    "XH430-W210": ("_data/dxl_x_info.yml xh430-w210", 2.5, 1.3, 50, 12.0, 212.6),
    "XH540-W270": ("_data/dxl_x_info.yml xh540-w270", 9.9, 4.9, 39, 12.0, 272.5),
    "MX-64(2.0)": ("docs/en/dxl/mx/mx-64-2.md", 6.0, 4.1, 63, 12.0, 200.0),
    "MX-106(2.0)": ("docs/en/dxl/mx/mx-106-2.md", 8.4, 5.2, 45, 12.0, 225.0),
    "MX-64": ("_data/dxl_mx_info.yml mx-64", 6.0, 4.1, 63, 12.0, 200.0),
    "MX-106": ("_data/dxl_mx_info.yml mx-106", 8.4, 5.2, 45, 12.0, 225.0),
    "AX-18A": ("docs/en/dxl/ax/ax-18a.md", 1.8, 2.2, 97, 12.0, 254.0),
    "XL-320": ("docs/en/dxl/x/xl320.md", 0.39, 1.1, 114, 7.4, 238.0),
}


@pytest.mark.parametrize("name", NEW_MODELS)
def test_table_against_the_page(name: str) -> None:
    page, number, protocol, rows = TABLES[name]
    m = servo_model(name)
    assert m.source.endswith(page)
    assert (m.model_number, m.protocol) == (number, protocol)
    assert model_by_number(number) is m  # a ping's model number finds it
    for reg, (address, size, access, default) in rows.items():
        r = m[reg]
        assert (r.address, r.size, r.access, r.default) == (address, size, Access(access),
                                                            default), (name, reg)


@pytest.mark.parametrize("name", NEW_MODELS)
def test_motor_figures_against_the_page(name: str) -> None:
    page, torque, current, rpm, volts, ratio = MOTORS[name]
    mot = servo_model(name).motor
    assert (mot.stall_torque_nm, mot.stall_current_a, mot.rated_voltage_v,
            mot.gear_ratio) == (torque, current, volts, ratio), page
    assert mot.no_load_speed_rad_s == pytest.approx(rpm * RPM_TO_RAD_S)


def test_per_page_differences() -> None:
    """The rows a page has or lacks (the X table builder's page flags)."""
    # XM540-W150 and the MX(2.0) pages: no Startup Configuration, no Backup Ready
    for name in ("XM540-W150", "MX-64(2.0)", "MX-106(2.0)", "XH430-W210"):
        assert not servo_model(name).has(Reg.STARTUP_CONFIGURATION), name
        assert not servo_model(name).has(Reg.BACKUP_READY), name
    assert servo_model("XM540-W150")[Reg.DRIVE_MODE].hi == 2  # "0 ~ 2" on its page
    # no External Ports on the X430 pages, no Acceleration Limit on the newer X pages
    assert not servo_model("XH430-W350").has(Reg.EXTERNAL_PORT_MODE_1)
    assert not servo_model("XM540-W270").has(Reg.ACCELERATION_LIMIT)
    # current units: 2.69 mA (X540, XH430), 3.36 mA (MX(2.0) pages "about 3.36[mA]")
    assert servo_model("XM540-W270").current_unit_a == 2.69e-3
    assert servo_model("MX-64(2.0)").current_unit_a == 3.36e-3
    # MX-64 / MX-106 Protocol 1: Drive Mode (10) on the MX-106 page only
    assert not servo_model("MX-64").has(Reg.DRIVE_MODE)
    assert servo_model("MX-106").has(Reg.DRIVE_MODE)
    # AX-18A: the AX-12A layout (compliance, no PID gains)
    assert servo_model("AX-18A").family is Family.AX
    assert not servo_model("AX-18A").has(Reg.P_GAIN)


def test_xl320_is_its_own_table() -> None:
    """XL-320 (xl320.md): Protocol 2, 300 deg over 1024 pulses, PID gains like MX on
    Protocol 1 (27-29), Control Mode (11), Torque Limit at 35, no Bus Watchdog, no Lock, no
    indirect addressing, baud values 0-3."""
    m = servo_model("XL-320")
    assert m.protocol == 2 and m.family is Family.MX1
    assert m.table_size == 53 and not m.indirect
    for absent in (Reg.BUS_WATCHDOG, Reg.LOCK, Reg.POSITION_P_GAIN, Reg.OPERATING_MODE,
                   Reg.ALARM_LED, Reg.MULTI_TURN_OFFSET):
        assert not m.has(absent), absent
    assert m.rad_per_pulse == pytest.approx(math.radians(300.0) / 1024)
    assert dict(m.baud_table) == {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000}
    # reserved bytes of the page: 10, 19-23, 26, 34, 43-44, 48
    for gap in (10, 19, 23, 26, 34, 43, 44, 48):
        assert m.owner[gap] is None, gap
    # its Shutdown bits (0 overload, 1 overheating, 2 input voltage) and back
    assert xl320_error_bits(xl320_shutdown_mask(0x07)) == 0x07
    assert xl320_error_bits(HW_OVERHEATING) == 0x02


def test_rehearsal_accepts_the_new_models(tmp_path: Path) -> None:
    for name in NEW_MODELS:
        assert name in REHEARSED_MODELS
        assert servo_spec(name) is MODELS[name].motor
    robot, _ = write_rig(tmp_path, ("XL-320", "MX-106(2.0)"))
    assert joint_servo_models(robot, ["j1", "j0"]) == ("MX-106(2.0)", "XL-320")
    with pytest.raises(SimError, match="did you mean 'XL-320'"):
        servo_spec("XL-32O")


# ---------------------------------------------------------------------------------------
# The mapping: the gain registers and their units per model
# ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", NEW_MODELS)
def test_mapping_gain_registers(name: str) -> None:
    """A tension maps to the model's own gain register (X: Position P Gain 0-16383, MX on
    Protocol 1 and XL-320: P Gain 0-254, AX: a compliance slope step) whose stiffness under
    the firmware model is the one asked for (AX: the nearest slope step)."""
    m = servo_model(name)
    d = JointDrive(model=m, layout=servo_layout(m))
    k_want = 0.3 * m.motor.stall_torque_nm  # N.m/rad: reachable by every family
    regs = map_to_registers([[0.2]], [[k_want]], [[0.0]], [d], [-1.0], [1.0])
    p = int(regs.p_gain[0, 0])
    v = m.motor.rated_voltage_v
    if m.family is Family.X:
        assert 0 < p <= 16383 and p <= m[Reg.POSITION_P_GAIN].hi  # type: ignore[operator]
        got = x_stiffness_nm_per_rad(p, m, v, mode=d.mode)
        # within half a gain unit of the stiffness asked for
        assert abs(got - k_want) <= 0.5 * x_stiffness_nm_per_rad(1, m, v, mode=d.mode) + 1e-9
        if d.layout.effort_register == Reg.GOAL_CURRENT:
            assert 0 < regs.effort[0, 0] <= m[Reg.CURRENT_LIMIT].default  # type: ignore[operator]
    elif m.family is Family.MX1:
        assert 0 < p <= m[Reg.P_GAIN].hi  # type: ignore[operator]
        got = mx1_stiffness_nm_per_rad(p, m, v)
        assert abs(got - k_want) <= 0.5 * mx1_stiffness_nm_per_rad(1, m, v) + 1e-9
    else:
        assert p in (2, 4, 8, 16, 32, 64, 128)
        tl = int(regs.effort[0, 0]) / 1023
        got = ax_stiffness_nm_per_rad(p, m, v, tl, 32 / 1023)
        assert got == pytest.approx(float(regs.achieved_nm_per_rad[0, 0]), rel=1e-6)
    # the goal is in the model's own pulses (XL-320 / AX: 1024 over 300 deg, centre 512)
    expect = m.center_pulse + 0.2 / m.rad_per_pulse
    assert abs(int(regs.goal[0, 0]) - expect) <= 1.0


def test_xl320_wire_blocks_skip_its_reserved_bytes() -> None:
    """The XL-320 command block is D/I/P, Goal Position, Moving Speed (27-33): a Protocol 2
    write may not span the reserved byte 34 before Torque Limit (35)."""
    m = servo_model("XL-320")
    lay = servo_layout(m)
    targets = lay.command.targets(m)
    assert lay.command_address == 27 and targets == list(range(27, 34))
    assert all(m.owner[a] is not None for a in targets)
    tel = lay.telemetry.targets(m)
    assert tel == list(range(24, 47))


# ---------------------------------------------------------------------------------------
# The real SDK against the emulated bus
# ---------------------------------------------------------------------------------------

def _open(port: str, protocol: int) -> tuple[sdk.PortHandler, sdk.PacketHandler]:
    bus = Bus(port, protocol=protocol, baud_bps=BAUD,
              reply_timeout_s=TEST_REPLY_TIMEOUT_S).open()
    assert isinstance(bus.port, sdk.PortHandler)
    return bus.port, sdk.PacketHandler(float(protocol))


@pytest.fixture(scope="module")
def buses() -> Iterator[dict[int, BusHandle]]:
    """The new models, one servo each (IDs 1..), one bus per protocol, at 1 Mbps."""
    out = {}
    handles = []
    for protocol in (1, 2):
        names = [n for n in NEW_MODELS if servo_model(n).protocol == protocol]
        cfg = [ServoConfig(servo_id=k + 1, model=n) for k, n in enumerate(names)]
        h = emulated_bus(None, servos=cfg, baud_bps=BAUD)
        out[protocol] = h.__enter__()
        handles.append(h)
    yield out
    for h in handles:
        h.__exit__(None, None, None)


def _sid(name: str) -> int:
    p = servo_model(name).protocol
    return [n for n in NEW_MODELS if servo_model(n).protocol == p].index(name) + 1


def _gain(name: str) -> str:
    m = servo_model(name)
    if m.family is Family.X:
        return Reg.POSITION_P_GAIN
    return Reg.P_GAIN if m.family is Family.MX1 else Reg.CW_COMPLIANCE_SLOPE


@pytest.mark.parametrize("name", NEW_MODELS)
def test_sdk_ping_read_write(name: str, buses: dict[int, BusHandle]) -> None:
    m = servo_model(name)
    port, pk = _open(buses[m.protocol].port, m.protocol)
    try:
        sid = _sid(name)
        number, result, _ = pk.ping(port, sid)
        assert (number, result) == (m.model_number, 0)
        g = m[_gain(name)]
        rd = pk.read2ByteTxRx if g.size == 2 else pk.read1ByteTxRx
        wr = pk.write2ByteTxRx if g.size == 2 else pk.write1ByteTxRx
        assert rd(port, sid, g.address)[:2] == (g.default, 0)
        assert wr(port, sid, g.address, 100) == (0, 0)
        assert rd(port, sid, g.address)[:2] == (100, 0)
        assert wr(port, sid, g.address, g.default) == (0, 0)
        # past the register's range: Data Range (Protocol 2) / the Range bit (Protocol 1)
        _, err = wr(port, sid, g.address, (g.hi or 0) + 1)
        assert err == (sdk.ERRNUM_DATA_RANGE if m.protocol == 2 else 0x08)
        # the goal position outside the angle / position limits is refused
        gp = m[Reg.GOAL_POSITION]
        hi = m.position_register_range[1]
        if m.family is not Family.X:
            ccw = m[Reg.CCW_ANGLE_LIMIT]
            assert pk.write2ByteTxRx(port, sid, ccw.address, hi // 2)[1] == 0
            _, err = pk.write2ByteTxRx(port, sid, gp.address, hi // 2 + 10)
            assert err == (sdk.ERRNUM_DATA_LIMIT if m.protocol == 2 else 0x02)
            assert pk.write2ByteTxRx(port, sid, ccw.address, ccw.default or 0)[1] == 0
        else:
            mx = m[Reg.MAX_POSITION_LIMIT]
            assert pk.write4ByteTxRx(port, sid, mx.address, 3000)[1] == 0
            assert pk.write4ByteTxRx(port, sid, gp.address, 3500)[1] == sdk.ERRNUM_DATA_LIMIT
            assert pk.write4ByteTxRx(port, sid, mx.address, 4095)[1] == 0
    finally:
        port.closePort()


def test_sdk_mx_protocol1_current_register(buses: dict[int, BusHandle]) -> None:
    """MX-64 / MX-106 Current (68): 2048 at no current, above it (4.5 mA a unit) while the
    servo drives toward a goal counter-clockwise of it, back to 2048 with torque off."""
    h = buses[1]
    emu = h.emulator
    assert emu is not None
    port, pk = _open(h.port, 1)
    try:
        for name in ("MX-64", "MX-106"):
            m = servo_model(name)
            sid = _sid(name)
            cur = m[Reg.CURRENT].address
            assert pk.read2ByteTxRx(port, sid, cur)[:2] == (2048, 0)
            pos = pk.read2ByteTxRx(port, sid, m[Reg.PRESENT_POSITION].address)[0]
            assert pk.write1ByteTxRx(port, sid, m[Reg.TORQUE_ENABLE].address, 1)[1] == 0
            assert pk.write2ByteTxRx(port, sid, m[Reg.GOAL_POSITION].address, pos + 400)[1] == 0
            emu.advance(0.002)
            assert pk.read2ByteTxRx(port, sid, cur)[0] > 2048 + 10
            assert pk.write1ByteTxRx(port, sid, m[Reg.TORQUE_ENABLE].address, 0)[1] == 0
            emu.advance(0.002)
            assert pk.read2ByteTxRx(port, sid, cur)[0] == 2048
    finally:
        port.closePort()


def test_sdk_xl320_rules(buses: dict[int, BusHandle]) -> None:
    """XL-320 on the wire: no Bus Watchdog (address 98 is past its table), EEPROM writes
    refused with torque on, its Hardware Error Status bit order and the Alert bit."""
    h = buses[2]
    emu = h.emulator
    assert emu is not None
    m = servo_model("XL-320")
    sid = _sid("XL-320")
    port, pk = _open(h.port, 2)
    try:
        assert pk.read1ByteTxRx(port, sid, 98)[1:] == (0, sdk.ERRNUM_ACCESS)
        te = m[Reg.TORQUE_ENABLE].address
        assert pk.write1ByteTxRx(port, sid, te, 1) == (0, 0)
        assert pk.write1ByteTxRx(port, sid, m[Reg.RETURN_DELAY_TIME].address, 0)[1] == \
            sdk.ERRNUM_ACCESS
        # Shutdown default 3 (overload, overheating): an overheat turns torque off
        h.request(cmd="fault", spec=f"overheat:servo={sid},for=0.05")
        emu.advance(0.02)
        val, result, err = pk.read1ByteTxRx(port, sid, m[Reg.HARDWARE_ERROR_STATUS].address)
        assert result == 0 and err & 0x80 and val == 0x02
        assert pk.read1ByteTxRx(port, sid, te)[0] == 0
        emu.advance(0.1)
        assert pk.reboot(port, sid)[0] == 0
        time.sleep(0.15)
        assert pk.read1ByteTxRx(port, sid, m[Reg.HARDWARE_ERROR_STATUS].address) == (0, 0, 0)
    finally:
        port.closePort()


# ---------------------------------------------------------------------------------------
# A two-joint rig of each model performs on the emulated bus
# ---------------------------------------------------------------------------------------

OPTS = emulated_bus_options(soft_start_s=0.3, soft_stop_s=0.2)


@pytest.mark.parametrize("name", NEW_MODELS)
def test_two_joint_rig_performs(name: str, tmp_path: Path) -> None:
    m = servo_model(name)
    # a tension the servo can hold (5 x its stall torque per rad) and a hold at each pose
    robot, scene = write_rig(tmp_path, (name, name), protocol=m.protocol, baud_bps=BAUD,
                             swing_rad=0.4, move_s=0.3, hold_s=0.3,
                             tension_nm=round(5.0 * m.motor.stall_torque_nm, 2))
    brep = plan_without_solver(scene, robot)
    hw = load_robot_hardware(robot)
    log = tmp_path / "rig.tel"
    with emulated_bus(robot) as h:
        res = perform(brep, hw, h.port, force=True, clock=LockstepClock(), telemetry=log,
                      options=OPTS, out=lambda s: None)
        emu = h.emulator
        assert emu is not None
        assert not emu.bank.torque_on.any(), "torque left on"
        models = {s.model.name for s in emu.servos}
    assert res.ok, [f.message for f in res.findings]
    assert models == {name}
    rec = read_log(log).records
    assert rec["ok"].all()
    # the servos followed the swing: joint 0 went out to most of +0.4 rad and came back
    pos = rec["meas_rad"][:, 0]
    assert 0.3 < float(np.max(pos)) < 0.6
    assert abs(float(pos[-1])) < 0.1


# ---------------------------------------------------------------------------------------
# The XL-320 has no bus watchdog: the guardian must reach its Torque Enable (24)
# ---------------------------------------------------------------------------------------

def test_guardian_packets_reach_the_xl320() -> None:
    """On Protocol 2 the broadcast writes Torque Enable at 64 (X); the XL-320 has it at 24
    and its table ends at 52, so the guardian also writes 24 to each XL-320 by ID."""
    servos = [(1, servo_model("XM430-W350")), (2, servo_model("XL-320")),
              (3, servo_model("XL-320"))]
    assert off_table_ids(2, servos) == (2, 3)
    assert off_table_ids(1, [(1, servo_model("AX-18A")), (2, servo_model("MX-64"))]) == ()
    packets = torque_off_packets(2, (2, 3))
    assert packets[0] == torque_off_broadcast(2)
    # FF FF FD 00 | ID | LEN 5 0 | WRITE | 24 0 | 0 | CRC
    assert [p[4] for p in packets[1:]] == [2, 3]
    assert all(p[7] == 0x03 and p[8:11] == b"\x18\x00\x00" for p in packets[1:])


def test_kill_9_on_an_xl320_rig_the_guardian_switches_torque_off(tmp_path: Path) -> None:
    robot, scene = write_rig(tmp_path, ("XL-320", "XL-320"), protocol=2, tension_nm=1.5,
                             hold_s=20.0)
    with emulated_bus(robot, in_process=False) as h:
        proc = subprocess.Popen(
            [sys.executable, "-m", "aer_robot.cli", "perform", str(scene), "--robot",
             str(robot), "--port", h.port, "--force", "--telemetry", str(tmp_path / "t.tel"),
             "--watchdog", str(TEST_WATCHDOG_S), "--reply-timeout",
             str(TEST_REPLY_TIMEOUT_S)],
            env={**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"},
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

        def torque() -> list[bool]:
            return [bool(s["torque_on"]) for s in h.request(cmd="state")["servos"]]

        def wait_for(cond: Callable[[], bool], what: str) -> None:
            deadline = time.monotonic() + 120.0
            while not cond():
                if time.monotonic() > deadline:
                    raise AssertionError(f"timed out waiting for {what}")
                time.sleep(0.02)

        try:
            wait_for(lambda: all(torque()) or proc.poll() is not None, "torque on")
            assert proc.poll() is None, proc.communicate()[0]
            proc.kill()  # SIGKILL: only the guardian is left to act
            proc.wait(timeout=120.0)
        finally:
            if proc.poll() is None:
                proc.kill()
        wait_for(lambda: not any(torque()), "the guardian's torque off")
