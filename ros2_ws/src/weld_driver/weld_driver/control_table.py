"""The Dynamixel X-series control table (XM430-W350 by default) and its unit conversions.

Addresses, sizes and defaults from the ROBOTIS e-Manual for the XM430-W350 (firmware 45+).
Addresses below 64 are EEPROM: writable only while Torque Enable is 0. Pure Python.
"""

from __future__ import annotations

import dataclasses
import math


@dataclasses.dataclass(frozen=True)
class Item:
    """One control table entry."""

    name: str
    address: int
    size: int            # [bytes] 1, 2 or 4
    default: int = 0
    writable: bool = True
    signed: bool = False

    @property
    def eeprom(self) -> bool:
        return self.address < EEPROM_END


EEPROM_END = 64

_ITEMS = [
    Item('model_number', 0, 2, 1020, writable=False),
    Item('model_information', 2, 4, 0, writable=False),
    Item('firmware_version', 6, 1, 45, writable=False),
    Item('id', 7, 1, 1),
    Item('baud_rate', 8, 1, 1),
    Item('return_delay_time', 9, 1, 250),
    Item('drive_mode', 10, 1, 0),
    Item('operating_mode', 11, 1, 3),
    Item('secondary_id', 12, 1, 255),
    Item('protocol_type', 13, 1, 2),
    Item('homing_offset', 20, 4, 0, signed=True),
    Item('moving_threshold', 24, 4, 10),
    Item('temperature_limit', 31, 1, 80),
    Item('max_voltage_limit', 32, 2, 160),
    Item('min_voltage_limit', 34, 2, 95),
    Item('pwm_limit', 36, 2, 885),
    Item('current_limit', 38, 2, 1193),
    Item('velocity_limit', 44, 4, 200),
    Item('max_position_limit', 48, 4, 4095),
    Item('min_position_limit', 52, 4, 0),
    Item('shutdown', 63, 1, 52),
    Item('torque_enable', 64, 1, 0),
    Item('led', 65, 1, 0),
    Item('status_return_level', 68, 1, 2),
    Item('registered_instruction', 69, 1, 0, writable=False),
    Item('hardware_error_status', 70, 1, 0, writable=False),
    Item('velocity_i_gain', 76, 2, 1920),
    Item('velocity_p_gain', 78, 2, 100),
    Item('position_d_gain', 80, 2, 0),
    Item('position_i_gain', 82, 2, 0),
    Item('position_p_gain', 84, 2, 800),
    Item('feedforward_2nd_gain', 88, 2, 0),
    Item('feedforward_1st_gain', 90, 2, 0),
    Item('bus_watchdog', 98, 1, 0, signed=True),
    Item('goal_pwm', 100, 2, 885, signed=True),
    Item('goal_current', 102, 2, 1193, signed=True),
    Item('goal_velocity', 104, 4, 0, signed=True),
    Item('profile_acceleration', 108, 4, 0),
    Item('profile_velocity', 112, 4, 0),
    Item('goal_position', 116, 4, 0, signed=True),
    Item('realtime_tick', 120, 2, 0, writable=False),
    Item('moving', 122, 1, 0, writable=False),
    Item('moving_status', 123, 1, 0, writable=False),
    Item('present_pwm', 124, 2, 0, writable=False, signed=True),
    Item('present_current', 126, 2, 0, writable=False, signed=True),
    Item('present_velocity', 128, 4, 0, writable=False, signed=True),
    Item('present_position', 132, 4, 0, writable=False, signed=True),
    Item('velocity_trajectory', 136, 4, 0, writable=False, signed=True),
    Item('position_trajectory', 140, 4, 0, writable=False, signed=True),
    Item('present_input_voltage', 144, 2, 120, writable=False),
    Item('present_temperature', 146, 1, 30, writable=False),
]

#: name -> Item
ITEMS = {item.name: item for item in _ITEMS}
#: Bytes of the table the software servo bus holds.
TABLE_SIZE = 147

MODEL_NUMBERS = {'XM430-W350': 1020, 'XM430-W210': 1030, 'XH430-W350': 1010,
                 'XM540-W270': 1120}

# Operating modes (address 11)
MODE_CURRENT = 0
MODE_VELOCITY = 1
MODE_POSITION = 3
MODE_EXTENDED_POSITION = 4

# Hardware error status bits (address 70)
HW_INPUT_VOLTAGE = 0x01
HW_OVERHEATING = 0x04
HW_MOTOR_ENCODER = 0x08
HW_ELECTRICAL_SHOCK = 0x10
HW_OVERLOAD = 0x20
HW_ERROR_NAMES = {HW_INPUT_VOLTAGE: 'input voltage', HW_OVERHEATING: 'overheating',
                  HW_MOTOR_ENCODER: 'motor encoder', HW_ELECTRICAL_SHOCK: 'electrical shock',
                  HW_OVERLOAD: 'overload'}

# Units
VELOCITY_UNIT_RPM = 0.229              # [rev/min] per present/profile velocity unit
ACCELERATION_UNIT_RPM2 = 214.577       # [rev/min^2] per profile acceleration unit
CURRENT_UNIT_A = 0.00269               # [A] per present current unit
RETURN_DELAY_UNIT_S = 2e-6             # [s] per return delay time unit
BUS_WATCHDOG_UNIT_S = 0.020            # [s] per bus watchdog unit
BUS_WATCHDOG_TRIPPED = -1              # Bus Watchdog (98) reads this after it has tripped

# Status Return Level (68): which instructions get a status packet
STATUS_RETURN_PING = 0                 # PING only
STATUS_RETURN_READ = 1                 # PING and READ (also SYNC_READ, BULK_READ)
STATUS_RETURN_ALL = 2                  # every instruction (the default; the driver needs it)

#: Sync read block: present current (126, 2) + velocity (128, 4) + position (132, 4).
STATE_BLOCK_ADDRESS = 126
STATE_BLOCK_SIZE = 10


def item(name: str) -> Item:
    """The control table entry called name; KeyError naming it when unknown."""
    try:
        return ITEMS[name]
    except KeyError:
        raise KeyError(f'{name!r} is not an X-series control table item') from None


def item_at(address: int) -> Item | None:
    """The entry that starts at address, or None."""
    for it in _ITEMS:
        if it.address == address:
            return it
    return None


def model_number(model: str) -> int:
    """Model number reported by PING for a servo model name, e.g. 1020 for 'XM430-W350'."""
    try:
        return MODEL_NUMBERS[model]
    except KeyError:
        raise KeyError(f'unknown servo model {model!r}; known: {sorted(MODEL_NUMBERS)}') from None


def hardware_error_text(status: int) -> str:
    """Names of the bits set in a Hardware Error Status value, e.g. 'overload'."""
    names = [name for bit, name in HW_ERROR_NAMES.items() if status & bit]
    return ', '.join(names) if names else 'none'


def velocity_to_units(rad_per_s: float) -> int:
    """Profile/goal velocity units (0.229 rpm) for a speed [rad/s], at least 1."""
    rpm = abs(rad_per_s) * 60.0 / (2.0 * math.pi)
    return max(1, int(round(rpm / VELOCITY_UNIT_RPM)))


def units_to_velocity(units: int) -> float:
    """[rad/s] from present velocity units (0.229 rpm)."""
    return units * VELOCITY_UNIT_RPM * 2.0 * math.pi / 60.0


def acceleration_to_units(rad_per_s2: float) -> int:
    """Profile acceleration units (214.577 rev/min^2) for [rad/s^2], at least 1."""
    rpm2 = abs(rad_per_s2) * 3600.0 / (2.0 * math.pi)
    return max(1, int(round(rpm2 / ACCELERATION_UNIT_RPM2)))


def units_to_acceleration(units: int) -> float:
    """[rad/s^2] from profile acceleration units."""
    return units * ACCELERATION_UNIT_RPM2 * 2.0 * math.pi / 3600.0


def to_signed(value: int, size: int) -> int:
    """Interpret an unsigned little-endian value of size bytes as two's complement."""
    bits = 8 * size
    return value - (1 << bits) if value & (1 << (bits - 1)) else value


def to_unsigned(value: int, size: int) -> int:
    """Two's complement encoding of value in size bytes."""
    return value & ((1 << (8 * size)) - 1)
