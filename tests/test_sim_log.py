"""lidarmap's log format: bit-exact round trips, streaming writes, crashes and corruption."""

from __future__ import annotations

import json
import struct
import threading
import time
import warnings
import zlib

import numpy as np
import pytest

from lidarmap.log import MAGIC, LogFormatError, LogWriter, read_log, write_log
from lidarmap.recording import GyroReadings, LidarSamples, Recording
from lidarmap.sim import load_scenario


@pytest.fixture(scope="module")
def run() -> Recording:
    return load_scenario("thesis-b").run(seed=2)


def without_log_flag(meta):
    return {k: v for k, v in meta.items() if k != "log_complete"}


@pytest.mark.parametrize("suffix", [".lmlog", ".lmlog.gz"])
def test_round_trip_is_bit_exact(tmp_path, run, suffix):
    path = write_log(tmp_path / f"run{suffix}", run)
    back = read_log(path)
    assert back.equals(run, meta=False)
    for name, stream in run.streams().items():
        for col, arr in stream.columns().items():
            got = getattr(getattr(back, name), col)
            assert got.dtype == arr.dtype and got.tobytes() == arr.tobytes(), (name, col)
    assert without_log_flag(back.meta) == json.loads(json.dumps(run.meta))
    assert back.meta["log_complete"] is True
    raw = path.read_bytes()
    assert raw[:2] == (b"\x1f\x8b" if suffix.endswith(".gz") else MAGIC[:2])


def test_writing_chunk_by_chunk_as_a_live_run_does(tmp_path, run):
    sc = load_scenario("thesis-b")
    sim = sc.simulator(seed=2)
    path = tmp_path / "live.lmlog"
    with LogWriter(path, sim.meta()) as log:
        for step in sc.plan.steps:
            step.apply(sim)
            for _ in range(10):
                log.write(sim.advance(step.duration / 10))
        rows = log.rows
    back = read_log(path)
    assert back.equals(run, meta=False)
    assert rows["lidar"] == len(run.lidar)


def test_a_log_cut_mid_chunk_reads_up_to_its_last_whole_chunk(tmp_path, run):
    path = tmp_path / "cut.lmlog"
    with LogWriter(path, {"source": "test"}) as log:
        first = run.between(0.0, 1.0)
        log.write(first)
        log.flush()
        size_after_first = path.stat().st_size
        log.write(run.between(1.0, 2.0))
    data = path.read_bytes()
    path.write_bytes(data[: size_after_first + 100])  # the second batch cut short
    with pytest.warns(RuntimeWarning, match="cut short"):
        back = read_log(path)
    assert back.meta["log_complete"] is False
    assert back.equals(first, meta=False)


def test_an_unclosed_gzip_log_keeps_what_was_flushed(tmp_path, run):
    # A program that dies without closing: the writer flushed, the END chunk never came.
    path = tmp_path / "crash.lmlog.gz"
    log = LogWriter(path, {"source": "test"}, flush_interval=0)
    log.write(run.between(0.0, 1.5))
    snapshot = path.read_bytes()  # what is on disk at the moment of the crash
    log.close()
    path.write_bytes(snapshot)
    back = read_log(path)
    assert back.meta["log_complete"] is False
    assert back.equals(run.between(0.0, 1.5), meta=False)


def test_the_timer_flushes_within_the_interval_without_further_writes(tmp_path, run):
    path = tmp_path / "timed.lmlog.gz"
    log = LogWriter(path, {}, flush_interval=0.2)
    try:
        part = run.between(0.0, 0.5)
        log.write(part)
        deadline = time.monotonic() + 3.0
        while True:
            time.sleep(0.05)
            tmp = tmp_path / "peek.lmlog.gz"
            tmp.write_bytes(path.read_bytes())
            with warnings.catch_warnings():  # before the flush the copy may end mid-chunk
                warnings.simplefilter("ignore", RuntimeWarning)
                back = read_log(tmp)
            if len(back.lidar) == len(part.lidar) or time.monotonic() > deadline:
                break
        assert len(back.lidar) == len(part.lidar)
    finally:
        log.close()


def test_concurrent_writers_lose_nothing(tmp_path, run):
    path = tmp_path / "threads.lmlog"
    pieces = [run.between(t, t + 0.25) for t in np.arange(0, 5.0, 0.25)]
    with LogWriter(path, {}) as log:
        threads = [
            threading.Thread(target=lambda ps=pieces[i::4]: [log.write_stream(p.lidar) for p in ps]) for i in range(4)
        ]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    back = read_log(path)
    assert len(back.lidar) == len(run.lidar)
    assert np.array_equal(np.sort(back.lidar.t), run.lidar.t)


def _tamper(path, offset, byte):
    data = bytearray(path.read_bytes())
    data[offset] ^= byte
    path.write_bytes(bytes(data))


def test_corruption_and_foreign_files_raise_with_file_and_offset(tmp_path, run):
    path = write_log(tmp_path / "ok.lmlog", run)
    size = path.stat().st_size
    _tamper(path, size // 2, 0x40)
    with pytest.raises(LogFormatError, match=r"ok\.lmlog.*checksum mismatch in the chunk at byte \d+"):
        read_log(path)

    other = tmp_path / "other.txt"
    other.write_text("FLASER 3 1.0 2.0 3.0\n")
    with pytest.raises(LogFormatError, match="not a lidarmap log"):
        read_log(other)
    empty = tmp_path / "empty.lmlog"
    empty.write_bytes(MAGIC)
    with pytest.raises(LogFormatError, match="no header"):
        read_log(empty)
    with pytest.raises(FileNotFoundError):
        read_log(tmp_path / "missing.lmlog")


def _chunk(kind: bytes, payload: bytes) -> bytes:
    head = struct.pack("<4sI", kind, len(payload))
    return head + payload + struct.pack("<I", zlib.crc32(head + payload))


def _header(**changes) -> bytes:
    base = {
        "format": "lidarmap-log",
        "version": 1,
        "streams": {"lidar": {"columns": [[c.name, c.dtype, c.unit] for c in LidarSamples.COLUMNS]}},
        "meta": {},
    }
    base.update(changes)
    return _chunk(b"HEAD", json.dumps(base).encode())


@pytest.mark.parametrize(
    "body,match",
    [
        (_header(version=2), "newer than this reader"),
        (_header(format="something-else"), "not a lidarmap-log header"),
        (_header(streams={"lidar": {"columns": [["t", "<f4", "s"]]}}), "declares columns"),
        (_chunk(b"HEAD", b"{not json"), "not UTF-8 JSON"),
        (_chunk(b"DATA", b""), "must be HEAD"),
        (_header() + _chunk(b"WHAT", b""), "unknown chunk kind"),
        (_header() + _chunk(b"DATA", b"\x04gyro" + struct.pack("<I", 0)), "undeclared stream"),
        (_header() + _chunk(b"DATA", b"\x05lidar" + struct.pack("<I", 3) + b"\x00" * 10), "expected"),
        (_header() + _chunk(b"END ", b"{}") + b"junk", "after the END"),
    ],
)
def test_malformed_logs_are_refused(tmp_path, body, match):
    path = tmp_path / "bad.lmlog"
    path.write_bytes(MAGIC + body)
    with pytest.raises(LogFormatError, match=match):
        read_log(path)


def test_a_stream_a_newer_writer_added_is_reported_not_silently_dropped(tmp_path):
    cols = [["t", "<f8", "s"], ["x", "<f8", "m"]]
    body = _header(streams={"sonar": {"columns": cols}}) + _chunk(
        b"DATA", b"\x05sonar" + struct.pack("<I", 2) + np.zeros(4).tobytes()
    )
    path = tmp_path / "future.lmlog"
    path.write_bytes(MAGIC + body)
    with pytest.warns(RuntimeWarning, match="'sonar' is not known.*2 rows"):
        back = read_log(path)
    assert len(back.lidar) == 0


def test_writer_refuses_bad_use(tmp_path, run):
    path = write_log(tmp_path / "a.lmlog", run)
    with pytest.raises(FileExistsError, match="the log exists already"):
        LogWriter(path)
    LogWriter(path, overwrite=True).close()
    assert len(read_log(path).lidar) == 0
    with pytest.raises(ValueError, match="JSON-compatible"):
        LogWriter(tmp_path / "b.lmlog", {"x": object()})
    with pytest.raises(ValueError, match="JSON-compatible"):
        LogWriter(tmp_path / "c.lmlog", {"x": float("nan")})
    with pytest.raises(ValueError, match="flush_interval"):
        LogWriter(tmp_path / "d.lmlog", flush_interval=-1)
    log = LogWriter(tmp_path / "e.lmlog")
    with pytest.raises(TypeError, match="Recording"):
        log.write({"lidar": []})
    with pytest.raises(TypeError, match="stream must be"):
        log.write_stream(np.zeros(3))
    log.close()
    log.close()  # idempotent
    with pytest.raises(ValueError, match="closed"):
        log.write_stream(run.gyro)
    with pytest.raises(ValueError, match="closed"):
        log.flush()


def test_numpy_values_in_meta_are_stored_as_json(tmp_path):
    path = tmp_path / "meta.lmlog"
    g = GyroReadings(t=[0.0, 0.001], rate=[0.1, 0.2], yaw=[0.0, 0.0002])
    with LogWriter(path, {"seed": np.int64(3), "pose": np.array([1.0, 2.0, 0.5])}) as log:
        log.write_stream(g)
    back = read_log(path)
    assert back.meta["seed"] == 3 and back.meta["pose"] == [1.0, 2.0, 0.5]
    assert back.gyro.equals(g)
