"""Protocol 2.0 packets: our builder/parser against ROBOTIS dynamixel_sdk, byte for byte."""

import dynamixel_sdk as sdk
import pytest

from weld_sim import protocol2 as p2
from weld_sim.errors import ProtocolError


class CapturePort:
    """The part of a PortHandler that PacketHandler.txPacket uses: records written bytes."""

    def __init__(self):
        self.is_using = False
        self.written = b''

    def clearPort(self):  # noqa: N802 (SDK name)
        pass

    def writePort(self, packet):  # noqa: N802
        self.written += bytes(packet)
        return len(packet)


def sdk_packet(dxl_id, instruction, params):
    ph = sdk.PacketHandler(2.0)
    port = CapturePort()
    tx = [0] * (10 + len(params))
    tx[4] = dxl_id
    tx[5], tx[6] = (len(params) + 3) & 0xFF, (len(params) + 3) >> 8
    tx[7] = instruction
    tx[8:8 + len(params)] = list(params)
    assert ph.txPacket(port, tx) == sdk.COMM_SUCCESS
    return port.written


def test_crc_table_is_the_sdk_table():
    ph = sdk.PacketHandler(2.0)
    data = bytes(range(256)) * 3
    assert p2.crc16(data) == ph.updateCRC(0, list(data), len(data))
    # the e-Manual's example: PING id 1 is FF FF FD 00 01 03 00 01 19 4E
    assert p2.build_instruction(1, p2.PING) == bytes.fromhex('ff ff fd 00 01 03 00 01 19 4e')


# Only payloads that need no stuffing: dynamixel_sdk 4.1.0's Python txPacket does not stuff
# (addStuffing rebinds a local list when the packet grows, so the caller's packet goes out
# unstuffed). The driver's packets never contain FF FF FD (ids 1..252, ticks < 4096).
@pytest.mark.parametrize('params', [b'', b'\x74\x00\x00\x08', b'\xff\xff\xfc\x01',
                                    bytes(range(250))])
def test_instruction_bytes_equal_the_sdk(params):
    assert p2.build_instruction(7, p2.WRITE, params) == sdk_packet(7, p2.WRITE, params)


def test_stuffing_round_trip_and_length_counts_stuffed_bytes():
    body = b'\x03\xff\xff\xfd\x10\xff\xff\xfd'
    assert p2.stuff(body) == b'\x03\xff\xff\xfd\xfd\x10\xff\xff\xfd\xfd'
    assert p2.unstuff(p2.stuff(body)) == body
    pkt = p2.build_instruction(1, p2.WRITE, body[1:])
    assert pkt[5] | (pkt[6] << 8) == len(p2.stuff(body)) + 2
    parsed = p2.parse_packet(pkt)
    assert parsed.params == body[1:] and parsed.instruction == p2.WRITE


def test_status_packet_parsed_by_the_sdk():
    """A status packet we build is accepted by the SDK's own receive path."""
    pkt = p2.build_status(3, p2.ERROR_ALERT | p2.ERR_DATA_LIMIT, b'\xff\xff\xfd\x05')

    class FeedPort(CapturePort):
        def __init__(self, data):
            super().__init__()
            self.data = bytearray(data)

        def readPort(self, n):  # noqa: N802
            out, self.data = bytes(self.data[:n]), self.data[n:]
            return out

        def isPacketTimeout(self):  # noqa: N802
            return True

    rx, result = sdk.PacketHandler(2.0).rxPacket(FeedPort(pkt), False)
    assert result == sdk.COMM_SUCCESS
    assert rx[8] == 0x86 and bytes(rx[9:13]) == b'\xff\xff\xfd\x05'


def test_parser_streams_split_and_resyncs_after_garbage_and_bad_crc():
    a = p2.build_status(1, 0, b'\x01\x02')
    b = p2.build_status(2, 0x80, b'\xff\xff\xfd')
    bad = bytearray(p2.build_status(3, 0, b'\x09'))
    bad[-1] ^= 0xFF
    stream = b'\x00\x13\xff' + a + bytes(bad) + b
    parser = p2.PacketParser()
    got = []
    for i in range(0, len(stream), 3):
        got += parser.feed(stream[i:i + 3])
    assert [(p.dxl_id, p.error, p.params) for p in got] == [(1, 0, b'\x01\x02'),
                                                            (2, 0x80, b'\xff\xff\xfd')]
    assert parser.crc_errors == 1


def test_parse_packet_errors_name_the_problem():
    with pytest.raises(ProtocolError, match='no Protocol 2.0 header'):
        p2.parse_packet(b'\x01\x02\x03')
    pkt = bytearray(p2.build_instruction(1, p2.PING))
    pkt[-2] ^= 1
    with pytest.raises(ProtocolError, match='CRC'):
        p2.parse_packet(bytes(pkt))
    with pytest.raises(ProtocolError, match='not a valid Dynamixel id'):
        p2.build_instruction(0xFD, p2.PING)


def test_error_text():
    assert p2.error_text(0) == 'none'
    assert p2.error_text(0x80) == 'hardware alert'
    assert p2.error_text(0x87) == 'hardware alert + access error'
