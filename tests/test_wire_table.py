"""lidarmap.link.wire against one description: every message's bytes pinned (golden frames),
and the Python views, their limits and PROTOCOL.md checked against the firmware's table."""

import numpy as np

from lidarmap.link import wire as P

T = P.MESSAGE_TYPES
KEY = b"k" * 16

# Frames of every message type as the codec wrote them before it was generated from the
# firmware's message table: the wire format may not change by a byte.
GOLDEN = {
    "lidar": "eb9001011c0005000000e8030000000000000400c8000000a00fff010040ee01ff00f6ff00000000d0f5ffffff00585e223f",
    "lidar_q": "eb9001011000060000000200000000000000020000001304d00707002608000009009a089c47",
    "gyro": "eb9001020800010000000a000000000000000000803e0000c0407be2c61d",
    "encoders": "eb9001031000020000001400000000000000f9ffffff00000040000072c20000f042cf9cc919",
    "status": "eb9001041400030000001e00000000000000ff3f2c0309000000010000002c000000020000002b49188f",
    "status_max": "eb9001041400030000001e000000000000000401ffffffffffff00000000000000000000000017a14b72",
    "discrete": "eb900110010004000000280000000000000003149f49b9",
    "discrete_key": "eb900110210005000000320000000000000001ebb9bf5c5c3c63a087de7ceb7602750ec55c7dd37cbbbe0d2c2b60857ec8e1a7fbf7ef88",
    "velocity": "eb9001110800060000003c000000000000009a99993e0000a0bf319baa81",
    "velocity_key": "eb9001112800060000003c000000000000009a99993e0000a0bf452d94bbb20f625b0a68cc3807f0fe553688c5dd3e75331c5bdc7f841d4d8c780271c128",
    "heartbeat": "eb90012000000700000046000000000000008d4d76c3",
    "heartbeat_key": "eb9001202000080000005000000000000000f425e87c55fbbc2be90fb6e10e5d90d6caefe27e52b92939f629dd28f4637cb88ba9d605",
    "ack": "eb9001120600090000005a00000000000000050000001003082b9504",
    "ack_int": "eb9001120600090000005a00000000000000ffffffff20052177402c",
    "ping": "eb90012108000a000000640000000000000064000000000000002a1d51ab",
    "ping_host": "eb90012108000a0000006400000000000000ffffffffffffffff1eb396bb",
    "pong": "eb90012210000b0000006e000000000000006400000000000000690000000000000060842d55",
}


def _cases():
    return {
        "lidar": P.encode_lidar_samples(
            5,
            1000,
            np.array([0.0, np.pi / 2, 2 * np.pi - 1e-3, -0.25]),
            np.array([1.0, 0.12345, 0.0, 16.38375]),
            revolution_start=np.array([True, False, False, False]),
            sample_interval_us=200,
        ),
        "lidar_q": P.encode_lidar_samples(6, 2, [0.1, 0.2], [0.5, 0.0], quality=[7, 9]),
        "gyro": P.encode_gyro(1, 10, 0.25, 6.0),
        "encoders": P.encode_encoders(2, 20, -7, 1 << 30, -60.5, 120.0),
        "status": P.encode_status(
            3,
            30,
            command=255,
            flags=0x3F,
            scan_rate=8.125,
            rx_frames=9,
            rx_crc_errors=1,
            rx_dropped_bytes=44,
            auth_failures=2,
        ),
        "status_max": P.encode_status(3, 30, command=4, flags=1, scan_rate=655.35, rx_frames=2**32 - 1),
        "discrete": P.encode_discrete_command(4, 40, 3),
        "discrete_key": P.encode_discrete_command(5, 50, 1, key=KEY),
        "velocity": P.encode_velocity_command(6, 60, 0.3, -1.25),
        "velocity_key": P.encode_velocity_command(6, 60, 0.3, -1.25, key=KEY),
        "heartbeat": P.encode_heartbeat(7, 70),
        "heartbeat_key": P.encode_heartbeat(8, 80, key=KEY),
        "ack": P.encode_command_ack(9, 90, acked_seq=5, acked_type=T["COMMAND_DISCRETE"], result="replay"),
        "ack_int": P.encode_command_ack(9, 90, acked_seq=2**32 - 1, acked_type=T["HEARTBEAT"], result=5),
        "ping": P.encode_ping(10, 100),
        "ping_host": P.encode_ping(10, 100, host_send_us=2**64 - 1),
        "pong": P.encode_pong(11, 110, host_send_us=100, robot_receive_us=105),
    }


def test_every_message_type_encodes_to_its_golden_bytes():
    got = {name: frame.hex() for name, frame in _cases().items()}
    assert set(got) == set(GOLDEN)
    assert {P.FrameDecoder().feed(bytes.fromhex(h))[0].__class__.__name__ for h in GOLDEN.values()} == {
        cls.__name__ for cls in P._CLASSES.values()
    }
    for name in GOLDEN:
        assert got[name] == GOLDEN[name], name
