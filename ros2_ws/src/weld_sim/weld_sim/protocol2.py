"""Dynamixel Protocol 2.0 packets: build, parse, CRC-16, byte stuffing. Pure Python.

Packet layout (ROBOTIS e-Manual, "Protocol 2.0")::

    FF FF FD 00 | ID | LEN_L LEN_H | INST | [ERROR] PARAM... | CRC_L CRC_H

LEN counts INST, (ERROR,) the parameters and the CRC. Inside INST..PARAM, every occurrence of
FF FF FD is sent as FF FF FD FD ("byte stuffing") and LEN counts the stuffed bytes. The CRC-16
(polynomial 0x8005, no reflection, initial 0) covers everything from the first header byte to
the last stuffed parameter byte.

The software servo bus (servo_bus_sim) speaks through this module; the driver itself talks
through ROBOTIS dynamixel_sdk, and the tests check both agree byte for byte.
"""

from __future__ import annotations

import dataclasses
import struct

from weld_sim.errors import ProtocolError

HEADER = b'\xff\xff\xfd\x00'
BROADCAST_ID = 0xFE
MAX_ID = 0xFC

# Instructions
PING = 0x01
READ = 0x02
WRITE = 0x03
REG_WRITE = 0x04
ACTION = 0x05
FACTORY_RESET = 0x06
REBOOT = 0x08
CLEAR = 0x10
STATUS = 0x55
SYNC_READ = 0x82
SYNC_WRITE = 0x83
FAST_SYNC_READ = 0x8A
BULK_READ = 0x92
BULK_WRITE = 0x93

INSTRUCTION_NAMES = {
    PING: 'PING', READ: 'READ', WRITE: 'WRITE', REG_WRITE: 'REG_WRITE', ACTION: 'ACTION',
    FACTORY_RESET: 'FACTORY_RESET', REBOOT: 'REBOOT', CLEAR: 'CLEAR', STATUS: 'STATUS',
    SYNC_READ: 'SYNC_READ', SYNC_WRITE: 'SYNC_WRITE', FAST_SYNC_READ: 'FAST_SYNC_READ',
    BULK_READ: 'BULK_READ', BULK_WRITE: 'BULK_WRITE',
}

# Status packet error field: bit 7 is the hardware alert, bits 0..6 an error number.
ERROR_ALERT = 0x80
ERR_NONE = 0x00
ERR_RESULT_FAIL = 0x01
ERR_INSTRUCTION = 0x02
ERR_CRC = 0x03
ERR_DATA_RANGE = 0x04
ERR_DATA_LENGTH = 0x05
ERR_DATA_LIMIT = 0x06
ERR_ACCESS = 0x07

ERROR_NAMES = {
    ERR_NONE: 'none', ERR_RESULT_FAIL: 'result fail', ERR_INSTRUCTION: 'instruction error',
    ERR_CRC: 'CRC error', ERR_DATA_RANGE: 'data range error',
    ERR_DATA_LENGTH: 'data length error', ERR_DATA_LIMIT: 'data limit error',
    ERR_ACCESS: 'access error',
}


def _make_crc_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


#: The Dynamixel CRC-16 table (poly 0x8005); equal to the one in ROBOTIS's SDK (tested).
CRC_TABLE = _make_crc_table()


def crc16(data: bytes | bytearray, crc: int = 0) -> int:
    """CRC-16 of data as Protocol 2.0 computes it (table-driven, MSB first)."""
    table = CRC_TABLE
    for byte in data:
        crc = ((crc << 8) ^ table[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert 0xFD after every FF FF FD in body (INST and parameters)."""
    out = bytearray()
    for b in body:
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Remove the 0xFD that stuffing added after each FF FF FD."""
    out = bytearray()
    i = 0
    while i < len(body):
        b = body[i]
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            if i + 1 < len(body) and body[i + 1] == 0xFD:
                i += 1
        i += 1
    return bytes(out)


def build_packet(dxl_id: int, instruction: int, payload: bytes = b'') -> bytes:
    """A complete packet: header, id, length, stuffed instruction+payload, CRC.

    :param dxl_id: 0..252 or BROADCAST_ID
    :param instruction: one of the instruction codes (STATUS for a status packet)
    :param payload: parameters, or for a status packet the error byte followed by parameters
    """
    if not 0 <= dxl_id <= 0xFE or dxl_id == 0xFD:
        raise ProtocolError(f'id {dxl_id} is not a valid Dynamixel id (0..252, 254)')
    body = stuff(bytes([instruction]) + bytes(payload))
    length = len(body) + 2
    if length > 0xFFFF:
        raise ProtocolError(f'packet length {length} does not fit in 16 bits')
    head = HEADER + bytes([dxl_id]) + struct.pack('<H', length)
    frame = head + body
    return frame + struct.pack('<H', crc16(frame))


def build_instruction(dxl_id: int, instruction: int, params: bytes = b'') -> bytes:
    """An instruction packet."""
    return build_packet(dxl_id, instruction, params)


def build_status(dxl_id: int, error: int = 0, params: bytes = b'') -> bytes:
    """A status packet: the error byte then the parameters."""
    return build_packet(dxl_id, STATUS, bytes([error & 0xFF]) + bytes(params))


@dataclasses.dataclass(frozen=True)
class Packet:
    """One parsed packet (stuffing removed). For status packets error is set and params follow it.
    """

    dxl_id: int
    instruction: int
    params: bytes
    error: int = 0
    raw: bytes = b''

    @property
    def is_status(self) -> bool:
        return self.instruction == STATUS


class PacketParser:
    """Incremental parser for a byte stream: feed() bytes, get whole packets back.

    Bad CRCs are counted in ``crc_errors`` and skipped; garbage before a header is dropped, as a
    device on a noisy RS-485 line does.
    """

    def __init__(self, max_length: int = 4096):
        self._buf = bytearray()
        self.max_length = max_length
        self.crc_errors = 0

    def feed(self, data: bytes) -> list[Packet]:
        """Add received bytes; return every complete, CRC-valid packet in order."""
        self._buf.extend(data)
        out = []
        while True:
            start = self._buf.find(HEADER[:3])
            if start < 0:
                # keep a possible partial header at the end
                del self._buf[:max(0, len(self._buf) - 2)]
                return out
            if start:
                del self._buf[:start]
            if len(self._buf) < 7:
                return out
            if self._buf[3] != 0x00:  # FF FF FD FD is stuffed data, not a header
                del self._buf[:1]
                continue
            length = self._buf[5] | (self._buf[6] << 8)
            if length < 3 or length > self.max_length:
                del self._buf[:1]
                continue
            total = 7 + length
            if len(self._buf) < total:
                return out
            frame = bytes(self._buf[:total])
            crc = frame[-2] | (frame[-1] << 8)
            if crc16(frame[:-2]) != crc:
                self.crc_errors += 1
                del self._buf[:1]
                continue
            del self._buf[:total]
            body = unstuff(frame[7:-2])
            inst = body[0]
            if inst == STATUS:
                if len(body) < 2:
                    continue
                out.append(Packet(frame[4], inst, body[2:], body[1], frame))
            else:
                out.append(Packet(frame[4], inst, body[1:], 0, frame))


def parse_packet(data: bytes) -> Packet:
    """Parse exactly one packet; raise ProtocolError naming what is wrong."""
    if not data.startswith(HEADER):
        raise ProtocolError(f'no Protocol 2.0 header in {data[:8].hex(" ")}')
    parser = PacketParser()
    packets = parser.feed(data)
    if parser.crc_errors:
        raise ProtocolError(f'CRC mismatch in packet {data.hex(" ")}')
    if len(packets) != 1:
        raise ProtocolError(f'expected one whole packet, got {len(packets)} from {data.hex(" ")}')
    return packets[0]


def error_text(error: int) -> str:
    """Human-readable status error byte, e.g. 'alert + access error'."""
    parts = ['hardware alert'] if error & ERROR_ALERT else []
    num = error & 0x7F
    if num or not parts:
        parts.append(ERROR_NAMES.get(num, f'unknown error {num}'))
    return ' + '.join(parts)
