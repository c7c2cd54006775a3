"""lidarmap.x4 against hand-built packets and an independent pure-Python reference."""

import math
import struct

import numpy as np
import pytest

from lidarmap import x4
from lidarmap.x4 import X4Decoder

# The same hand-worked packets as firmware/tests/test_x4.cpp.
NORMAL = bytes([0xAA, 0x55, 0x00, 0x03, 0x01, 0x05, 0x01, 0x0A, 0xDA, 0x51, 0xA0, 0x0F, 0x00, 0x00, 0xD0, 0x07])
ZERO = bytes([0xAA, 0x55, 0xA1, 0x01, 0x41, 0x00, 0x41, 0x00, 0x6B, 0x5D, 0x60, 0x09])


def build_packet(ct, fsa_deg, lsa_deg, distances_mm):
    """An X4 packet written from the development manual, independently of the decoder."""
    fsa = (int(round(fsa_deg * 64)) << 1) | 1
    lsa = (int(round(lsa_deg * 64)) << 1) | 1
    si = [int(round(d * 4)) for d in distances_mm]
    words = [0x55AA, ct | (len(si) << 8), fsa, lsa] + si
    cs = 0
    for w in words:
        cs ^= w
    return struct.pack("<HBBHHH", 0x55AA, ct, len(si), fsa, lsa, cs) + struct.pack(f"<{len(si)}H", *si)


def reference_angles(fsa_deg, lsa_deg, distances_mm):
    n = len(distances_mm)
    span = (lsa_deg - fsa_deg) % 360.0
    out = []
    for i, d in enumerate(distances_mm):
        a = fsa_deg + (span * i / (n - 1) if n > 1 else 0.0)
        if d > 0:
            a += math.degrees(math.atan(21.8 * (155.3 - d) / (155.3 * d)))
        out.append(math.radians(a % 360.0))
    return np.array(out)


def test_hand_built_normal_packet():
    (p,) = X4Decoder().feed(NORMAL)
    assert not p.zero and p.scan_rate is None
    np.testing.assert_allclose(p.ranges, [1.0, 0.0, 0.5], atol=0)
    # 10 - 6.762186, 15 (no return: no correction), 20 - 5.527499 degrees
    np.testing.assert_allclose(np.degrees(p.angles), [3.237814, 15.0, 14.472501], atol=1e-5)


def test_hand_built_zero_packet_gives_scan_rate():
    (p,) = X4Decoder().feed(ZERO)
    assert p.zero
    assert p.scan_rate == pytest.approx(8.0)
    np.testing.assert_allclose(p.ranges, [0.6])
    np.testing.assert_allclose(np.degrees(p.angles), [354.560309], atol=1e-5)


def test_zero_packet_without_frequency_has_no_scan_rate():
    (p,) = X4Decoder().feed(build_packet(0x01, 0.0, 0.0, [1000]))
    assert p.zero and p.scan_rate is None


def test_builder_reproduces_hand_bytes():
    assert build_packet(0x00, 10.0, 20.0, [1000, 0, 500]) == NORMAL
    assert build_packet(0xA1, 0.5, 0.5, [600]) == ZERO


def test_random_packets_match_reference_in_random_chunks():
    rng = np.random.default_rng(3)
    stream, expected = bytearray(), []
    for _ in range(300):
        n = int(rng.integers(1, 60))
        fsa = float(rng.integers(0, 23040)) / 64
        lsa = float(rng.integers(0, 23040)) / 64
        d = (rng.integers(0, 40000, n) * (rng.random(n) > 0.2)) / 4.0  # some zeros
        stream += build_packet(int(rng.integers(0, 2)), fsa, lsa, d)
        expected.append((reference_angles(fsa, lsa, d), d / 1000.0))
    dec, got, pos = X4Decoder(), [], 0
    while pos < len(stream):
        k = int(rng.integers(1, 700))
        got += dec.feed(bytes(stream[pos : pos + k]))
        pos += k
    assert len(got) == len(expected)
    for p, (angles, ranges) in zip(got, expected):
        np.testing.assert_allclose(p.ranges, ranges, atol=0)
        diff = np.angle(np.exp(1j * (p.angles - angles)))
        assert np.abs(diff).max() < 1e-9
    assert dec.dropped_bytes == 0 and dec.checksum_errors == 0


def test_bad_checksum_then_good_packet():
    bad = bytearray(NORMAL)
    bad[10] ^= 0x04
    dec = X4Decoder()
    got = dec.feed(bytes(bad) + ZERO)
    assert [p.zero for p in got] == [True]
    assert dec.checksum_errors == 1
    assert dec.dropped_bytes == len(NORMAL)


def test_split_packet_and_garbage_before_header():
    dec = X4Decoder()
    garbage = bytes([0x00, 0xAA, 0x12, 0xAA, 0x55, 0x00, 0x00, 0x7F])
    assert dec.feed(garbage + NORMAL[:7]) == []
    assert dec.pending_bytes == 7
    (p,) = dec.feed(NORMAL[7:])
    assert p.ranges[0] == pytest.approx(1.0)
    assert dec.dropped_bytes == len(garbage)


def test_noise_flood_does_not_hang_and_real_packets_survive():
    rng = np.random.default_rng(0)
    noise = rng.integers(0, 256, 200_000, dtype=np.uint8).tobytes()
    dec = X4Decoder()
    got = dec.feed(noise + NORMAL + ZERO)
    assert len(got) >= 2 and got[-1].zero and not got[-2].zero
    assert dec.dropped_bytes >= len(noise) - 600  # at most one packet of noise may pass as valid


def test_angle_correction_helper_in_si():
    assert x4.angle_correction(1.0) == pytest.approx(math.radians(-6.762186), abs=1e-8)
    assert x4.angle_correction(0.0) == 0.0


def test_commands_and_bad_input():
    assert x4.X4_START_SCAN == b"\xa5\x60" and x4.X4_STOP == b"\xa5\x65"
    dec = X4Decoder()
    with pytest.raises(TypeError, match="data"):
        dec.feed("AA55")
    with pytest.raises(TypeError, match="data"):
        dec.feed([0xAA, 0x55])
    assert dec.feed(b"") == []
    assert len(dec.feed(memoryview(bytearray(NORMAL)))) == 1


def test_strided_buffer_is_refused():
    with pytest.raises(TypeError, match="contiguous"):
        X4Decoder().feed(memoryview(NORMAL + NORMAL)[::2])
