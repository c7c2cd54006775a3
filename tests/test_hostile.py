"""Hostile and unlucky input: threads on one object, decompression bombs, damaged logs,
type confusion in configurations, non-finite state, and the one error family."""

from __future__ import annotations

import gzip
import json
import os
import struct
import threading
import zlib

import numpy as np
import pytest

import lidarmap
from lidarmap import EKF, IcpMatcher, MapperConfig, OccupancyGrid, PoseGraph
from lidarmap.cli import main
from lidarmap.errors import (
    ArgumentError,
    ArgumentTypeError,
    ConfigError,
    Error,
    LinkError,
    LogFormatError,
    LogLimitError,
    MapFileError,
    NumericalError,
)
from lidarmap.io import ReadLimits, read_carmen, read_limits
from lidarmap.log import MAGIC, LogWriter, read_log, write_log
from lidarmap.recording import LidarSamples, Recording

THREADS = 4
FLASER = "FLASER 3 1.0 2.0 3.0 0.1 0.2 0.3 0.1 0.2 0.3 {t} host 0.5"


def _hammer(work, n_threads: int = THREADS) -> list:
    """Run work(k) in n threads at once; returns the exceptions they raised."""
    errors: list = []
    barrier = threading.Barrier(n_threads)

    def run(k):
        try:
            barrier.wait()
            work(k)
        except BaseException as exc:  # noqa: BLE001 - collected and reported by the test
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(k,)) for k in range(n_threads)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return errors


def _room_scan(pose=(0.0, 0.0, 0.0), n=720) -> np.ndarray:
    """Points (m) of a 4 x 3 m rectangular room seen from pose, in the sensor frame."""
    x0, y0, th = pose
    phi = np.linspace(0, 2 * np.pi, n, endpoint=False) + th
    d = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    with np.errstate(divide="ignore"):
        tx = np.where(d[:, 0] > 0, (2.0 - x0) / d[:, 0], (-2.0 - x0) / d[:, 0])
        ty = np.where(d[:, 1] > 0, (1.5 - y0) / d[:, 1], (-1.5 - y0) / d[:, 1])
    r = np.minimum(np.abs(tx), np.abs(ty))
    c, s = np.cos(-th), np.sin(-th)
    world = d * r[:, None]
    return world @ np.array([[c, s], [-s, c]]).T


# ---------------------------------------------------------------- 1. threads


def test_posegraph_optimize_while_other_threads_add_nodes_and_edges():
    g = PoseGraph()
    n = 300
    g.add_nodes(np.column_stack([np.arange(n) * 1.01, np.zeros(n), np.zeros(n)]))
    g.add_edges(
        np.arange(n - 1), np.arange(1, n), np.tile([1.0, 0.0, 0.0], (n - 1, 1)), np.tile([1e4, 1e4, 1e3], (n - 1, 1))
    )
    stop = threading.Event()
    added = []

    optimised = []

    def work(k):
        if k == 0:
            try:
                while len(optimised) < 15:
                    try:
                        r = g.optimize()
                    except ArgumentError as exc:  # a node added, its edge not yet: a fair refusal
                        assert "not linked by edges to a fixed node" in str(exc)
                        continue
                    assert np.isfinite(r.final_chi2)
                    optimised.append(r)
            finally:
                stop.set()
            return
        for _ in range(400):  # bounded: the graph must not outgrow the test
            if stop.is_set():
                break
            a = g.add_node((k, 1.0, 0.0))
            b = g.add_node((k + 1.0, 1.0, 0.0))
            g.add_edge(0, a, (k, 1.0, 0.0), information=(1e4, 1e4, 1e3))
            g.add_edges([a], [b], [(1.0, 0.0, 0.0)], [(1e4, 1e4, 1e3)])
            g.poses, g.chi2()  # noqa: B018 - reads while the optimiser runs
            added.append(2)

    assert _hammer(work) == []
    assert g.num_nodes == n + sum(added)
    assert g.poses.shape == (g.num_nodes, 3)
    r = g.optimize()
    assert r.converged and r.final_chi2 < 1e-6


def test_ekf_from_four_threads_stays_finite_and_returns_each_callers_nis():
    f = EKF(P0=(1e-4, 1e-4, 1e-4), Q=(1e-3, 1e-3, 1e-3), R=(1e-2, 1e-2, 1e-2))

    def work(k):
        for i in range(1500):
            step = (i + k) % 4
            if step == 0:
                f.predict(0.1, 0.05, 0.01)
            elif step == 1:
                f.predict_odometry((0.001, 0.0, 0.0005), 0.01)
            elif step == 2:
                assert np.isfinite(f.update(f.x))
            else:
                assert np.isfinite(f.update_heading(0.1, 1e-3))

    assert _hammer(work) == []
    assert np.isfinite(f.x).all() and np.isfinite(f.P).all()
    np.testing.assert_array_equal(f.P, f.P.T)


def test_icp_matcher_from_four_threads_matches_one_thread():
    target, source = _room_scan(), _room_scan((0.05, -0.03, 0.04))
    methods = ["point_to_line", "point_to_point", "point_to_point"]
    gates = [0.2, 0.2, 1.0]  # the last one takes the kd-tree, built on first need
    expected = [IcpMatcher(target).align(source, method=m, max_distance=d) for m, d in zip(methods, gates)]
    shared = IcpMatcher(target)
    results: dict = {}

    def work(k):
        for r in range(6):
            i = (r + k) % 3
            results[(k, r)] = (i, shared.align(source, method=methods[i], max_distance=gates[i]))

    assert _hammer(work) == []
    assert len(results) == THREADS * 6
    for i, res in results.values():
        np.testing.assert_allclose(res.matrix, expected[i].matrix, rtol=0, atol=1e-12)
        assert res.correspondences == expected[i].correspondences


# ---------------------------------------------------------------- 2. bombs


def _gzip_zeros(path, header: bytes, n_zero: int) -> None:
    """header, then n_zero zero bytes, gzip-compressed in pieces (never all in memory)."""
    block = bytes(1 << 20)
    with gzip.open(path, "wb", compresslevel=1) as fh:
        fh.write(header)
        left = n_zero
        while left:
            fh.write(block[: min(left, len(block))])
            left -= min(left, len(block))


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


def test_an_lmlog_bomb_stops_at_the_total_limit_not_in_memory_error(tmp_path):
    path = tmp_path / "bomb.lmlog.gz"
    # A DATA chunk that declares 40 MiB of payload, all zeros: small on disk.
    _gzip_zeros(path, MAGIC + _header() + struct.pack("<4sI", b"DATA", 40 << 20), 40 << 20)
    assert path.stat().st_size < 1 << 20
    with read_limits(max_total_bytes=8 << 20):
        with pytest.raises(LogLimitError, match=r"bomb\.lmlog\.gz: .*more than 8388608 bytes.*max_total_bytes"):
            read_log(path)
    with pytest.raises(LogLimitError, match="max_chunk_bytes"):
        read_log(path, limits=ReadLimits(max_chunk_bytes=1 << 20))


def test_a_clf_holding_one_huge_line_stops_at_the_line_limit(tmp_path):
    path = tmp_path / "bomb.clf.gz"
    _gzip_zeros(path, FLASER.format(t=1.0).encode() + b"\nFLASER 3 ", 17 << 20)  # one line of 17 MiB
    with pytest.raises(LogLimitError, match=r"bomb\.clf\.gz:2: line longer than 16777216 bytes") as info:
        read_carmen(path)
    assert info.value.line == 2
    with read_limits(max_line_bytes=1 << 10):  # a lower limit, a shorter line
        with pytest.raises(LogLimitError, match="longer than 1024 bytes"):
            read_carmen(path)
    with pytest.raises(LogLimitError, match="longer than 2048 bytes"):  # or for one call
        lidarmap.io.read_log(path, "carmen", limits=ReadLimits(max_line_bytes=2048))
    with pytest.raises(LogLimitError, match=r"bomb\.clf\.gz: holds more than 4096 bytes once decompressed"):
        lidarmap.io.read_log(path, "carmen", limits=ReadLimits(max_total_bytes=4096))


def test_cli_replay_of_a_bomb_prints_one_line_and_exits_2(tmp_path, capsys):
    path = tmp_path / "bomb.clf.gz"
    _gzip_zeros(path, b"FLASER 3 ", 2 << 20)
    assert main(["replay", str(path), "--no-window", "--out", str(tmp_path / "out"), "--max-line-bytes", "1M"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("lidarmap replay: error: ") and "--max-line-bytes" in err[0]


# ---------------------------------------------------------------- 3. silent loss


def _live_log(path, n_chunks=40, rows=50) -> tuple[list[int], int]:
    """A log written chunk by chunk as a live run does; returns each chunk's byte offset."""
    with LogWriter(path, {"source": "test"}, flush_interval=0) as w:
        for k in range(n_chunks):
            t = k + np.arange(rows) / rows
            w.write_stream(
                LidarSamples(
                    t=t,
                    angle=np.linspace(0, 6, rows),
                    range=np.full(rows, 1.5),
                    quality=np.full(rows, 100, dtype=np.uint8),
                )
            )
    raw = path.read_bytes()
    offsets, pos = [], len(MAGIC)
    while pos < len(raw):
        offsets.append(pos)
        pos += 12 + struct.unpack_from("<I", raw, pos + 4)[0]
    return offsets, n_chunks * rows


def _flip(path, offset, mask=0x20):
    data = bytearray(path.read_bytes())
    data[offset] ^= mask
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("where", ["payload", "length"])
def test_a_damaged_middle_chunk_is_an_error_and_salvage_recovers_the_rest(tmp_path, where):
    path = tmp_path / "live.lmlog"
    offsets, total = _live_log(path)
    chunk5 = offsets[4]  # HEAD is chunk 1; chunk 5 is the fourth DATA chunk
    _flip(path, chunk5 + (40 if where == "payload" else 6), 0x01 if where == "payload" else 0x40)
    with pytest.raises(
        LogFormatError, match=rf"live\.lmlog: .*chunk at byte {chunk5} \(chunk 5 of the file\).*salvage"
    ):
        read_log(path)
    with pytest.warns(RuntimeWarning, match=r"salvaged: skipped 1 damaged part.*rows lost: 50 lidar"):
        rec = read_log(path, salvage=True)
    assert len(rec.lidar) == total - 50
    report = rec.meta["salvage"]
    assert report["lost_rows"] == {"lidar": 50} and report["lost_rows_exact"] is True
    assert rec.meta["log_complete"] is False
    assert np.all(np.diff(rec.lidar.t) > 0)  # the rows before and after, in order


def test_only_a_cut_tail_is_a_warning(tmp_path):
    path = tmp_path / "live.lmlog"
    offsets, total = _live_log(path)
    raw = path.read_bytes()
    path.write_bytes(raw[: offsets[-2] + 30])  # the last DATA chunk cut short; no END
    with pytest.warns(RuntimeWarning, match="cut short"):
        rec = read_log(path)
    assert len(rec.lidar) == total - 50 and rec.meta["log_complete"] is False
    path.write_bytes(raw[: offsets[-1]] + bytes(4096))  # a crash left zeros after the last chunk
    with pytest.warns(RuntimeWarning, match="cut short"):
        assert len(read_log(path).lidar) == total


def test_cli_replay_salvage(tmp_path, capsys):
    from lidarmap.sim import load_scenario

    rec = load_scenario("thesis-a").run(seed=0)
    path = tmp_path / "run.lmlog"
    with LogWriter(path, rec.meta) as w:  # a live log: small chunks
        t = rec.lidar.t
        for t0 in np.arange(t[0], t[-1], 0.5):
            w.write(rec.between(t0, t0 + 0.5))
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2] ^= 0x01
    path.write_bytes(bytes(raw))
    out = str(tmp_path / "out")
    assert main(["replay", str(path), "--no-window", "--out", out]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "checksum mismatch" in err[0] and "--salvage" in err[0]
    assert main(["replay", str(path), "--no-window", "--out", out, "--salvage"]) == 0
    err = capsys.readouterr().err
    assert "lidarmap replay: warning: " in err and "rows lost:" in err


# ---------------------------------------------------------------- 4. configs


@pytest.mark.parametrize(
    "data, key",
    [
        ({"scan": {"deskew": "false"}}, r"scan\.deskew must be a boolean .*the string 'false'"),
        ({"icp": {"recover": "no"}}, r"icp\.recover must be a boolean"),
        ({"icp": {"recover": 1}}, r"icp\.recover must be a boolean"),
        ({"icp": {"max_distance": True}}, r"icp\.max_distance must be a number"),
        ({"icp": {"max_distance": "0.1"}}, r"icp\.max_distance must be a number"),
        ({"icp": {"max_distance": float("nan")}}, r"icp\.max_distance must be a finite number"),
        ({"icp": {"max_iterations": 2.5}}, r"icp\.max_iterations must be a whole number"),
        ({"icp": {"max_iterations": 2**40}}, r"icp\.max_iterations must be at most"),
        ({"grid": {"p_occ": 1.5}}, r"grid\.p_occ/p_free must be probabilities"),
        ({"ekf": {"Q": [1e-3, "x", 1e-3]}}, r"ekf\.Q\[1\] must be a number"),
        ({"loop": {"enabled": "yes"}}, r"loop\.enabled must be a boolean"),
        ({"icp": {"kernel": 3}}, r"icp\.kernel must be a string"),
    ],
)
def test_config_types_and_ranges_name_the_key_path(data, key):
    with pytest.raises(ConfigError, match=key):
        MapperConfig.from_dict(data)


def test_yaml_booleans_only_and_the_file_is_named(tmp_path):
    good = tmp_path / "good.yaml"
    good.write_text("scan:\n  deskew: false\nicp:\n  recover: no\n")  # YAML booleans (1.1: no = false)
    cfg = MapperConfig.from_yaml(good)
    assert cfg.scan.deskew is False and cfg.icp.recover is False
    bad = tmp_path / "bad.yaml"
    bad.write_text("scan:\n  deskew: 'false'\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: scan\.deskew must be a boolean"):
        MapperConfig.from_yaml(bad)
    assert isinstance(ConfigError("x"), ValueError)


# ---------------------------------------------------------------- 5. non-finite state


def test_ekf_refuses_steps_whose_result_is_not_finite():
    f = EKF()
    x, P = f.x, f.P
    with pytest.raises(NumericalError, match="non-finite"):
        f.predict(1e308, 0, 1e10)
    with pytest.raises(NumericalError):
        f.predict_odometry((1e308, 1e308, 0.0), 1.0)
    with pytest.raises(NumericalError):
        f.update((1e308, -1e308, 0.0))
    np.testing.assert_array_equal(f.x, x)
    np.testing.assert_array_equal(f.P, P)
    f.Q = np.eye(3) * 1e308
    with pytest.raises(NumericalError):
        for _ in range(4):
            f.predict(1.0, 0.0, 1.0)
    assert np.isfinite(f.x).all() and np.isfinite(f.P).all()
    with pytest.raises(ArgumentError, match="dt must be >= 0"):
        f.predict(1.0, 0.0, -1.0)


def test_posegraph_never_reports_converged_on_a_non_finite_chi2():
    g = PoseGraph()
    g.add_node((0.0, 0.0, 0.0))
    g.add_node((1e300, 0.0, 0.0))
    g.add_edge(0, 1, (-1e300, 0.0, 0.0), information=(1e10, 1e10, 1e10))
    with pytest.raises(NumericalError, match=r"edge 0 \(0 -> 1\).*not finite"):
        g.optimize()
    h = PoseGraph()
    for x in (0.0, 1.0, 2.5):
        h.add_node((x, 0.0, 0.0))
    for i, j, dx in ((0, 1, 1.0), (1, 2, 1.0), (0, 2, 2.0)):
        h.add_edge(i, j, (dx, 0.0, 0.0), information=np.eye(3) * 1e308)
    r = h.optimize()
    assert np.isfinite(r.final_chi2) and r.converged is False


def test_icp_refuses_huge_points_with_a_clear_error():
    with pytest.raises(NumericalError, match="target has a coordinate beyond"):
        IcpMatcher(np.array([[1e308, 1e308], [-1e308, -1e308], [0.0, 0.0]]))
    m = IcpMatcher(_room_scan())
    with pytest.raises(NumericalError, match="source has a coordinate beyond"):
        m.align(np.array([[1e308, 0.0], [-1e308, 0.0]]))
    with pytest.raises(ArgumentError, match="init must be"):
        m.align(_room_scan(), init=(1e300, 0.0, 0.0))


def test_non_finite_stamps_in_an_lmlog_are_errors_with_the_offset(tmp_path):
    for bad in (np.nan, 1e308):
        t = np.array([0.0, 0.1, bad])
        body = b"\x05lidar" + struct.pack("<I", 3) + t.tobytes() + np.zeros(3).tobytes() * 2 + bytes(3)
        path = tmp_path / "stamps.lmlog"
        path.write_bytes(MAGIC + _header() + _chunk(b"DATA", body))
        with pytest.raises(
            LogFormatError, match=r"stamps\.lmlog: DATA chunk at byte \d+ \(lidar\): row 2 .*time stamp"
        ):
            read_log(path)


def test_non_finite_readings_are_counted_no_returns_not_errors(tmp_path):
    path = tmp_path / "readings.clf"
    path.write_text(
        FLASER.format(t=1.0).replace("2.0", "nan") + "\n" + FLASER.format(t=2.0).replace("3.0", "1e308") + "\n"
    )
    log = read_carmen(path)
    assert log.metadata["invalid_readings"] == 2
    assert log.ranges[0][1] == 0.0 and log.ranges[1][2] == 0.0
    rec = Recording(
        lidar=LidarSamples(
            t=np.array([0.0, 0.1]),
            angle=np.array([0.0, 1.0]),
            range=np.array([np.nan, 1.0]),
            quality=np.array([0, 9], dtype=np.uint8),
        )
    )
    back = read_log(write_log(tmp_path / "r.lmlog", rec))
    assert back.meta["non_finite_values"] == {"lidar": 1}


# ---------------------------------------------------------------- 6. error quality


def test_integers_beyond_32_bits_name_the_argument():
    g = PoseGraph()
    g.add_node((0, 0, 0))
    with pytest.raises(ArgumentError, match="max_iterations must be <= 2147483647"):
        g.optimize(max_iterations=2**31)
    with pytest.raises(ArgumentError, match="max_iterations"):
        IcpMatcher(_room_scan()).align(_room_scan(), max_iterations=2**31)
    with pytest.raises(ArgumentError, match="coarse_stride"):
        IcpMatcher(_room_scan()).align(_room_scan(), coarse_stride=2**40)
    with pytest.raises(ArgumentError, match="normal_neighbors"):
        IcpMatcher(_room_scan(), normal_neighbors=2**31)
    with pytest.raises(ArgumentError, match="i = 4294967296 is not a node"):
        g.fix(2**32)
    with pytest.raises(ArgumentError, match="v is too large"):
        EKF().predict(10**400, 0.0, 1.0)


@pytest.mark.parametrize(
    "body, match",
    [
        (_chunk(b"HEAD", b"[" * 100000 + b"]" * 100000), "not UTF-8 JSON"),
        (_header(streams={"lidar": {"columns": [[1, 2]]}}), "a column must be"),
        (_header(streams={"lidar": {"columns": [["t", "foo", "s"]]}}), "is not a dtype"),
        (_header(streams={"x": {"columns": [["t", "O", "s"]]}}), "not a little-endian number"),
        (_header(streams={"x": {"columns": [["t", "(3,)f8", "s"]]}}), "not a little-endian number"),
        (_header(streams={"x": {"columns": [["t", ">f8", "s"]]}}), "not a little-endian number"),
        (_header(streams={"x": {"columns": "abc"}}), "'columns' must be a non-empty list"),
        (_header(streams={"x": []}), "'columns' must be a non-empty list"),
        (_header(meta=[1, 2]), "meta must be a JSON object"),
        (_header(version=True), "bad format version"),
    ],
)
def test_crafted_lmlog_headers_raise_log_format_error(tmp_path, body, match):
    path = tmp_path / "crafted.lmlog"
    path.write_bytes(MAGIC + body)
    with pytest.raises(LogFormatError, match=match):
        read_log(path)


def test_occupancy_grid_load_errors(tmp_path):
    yml = tmp_path / "map.yaml"
    yml.write_text("image: map.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n")
    (tmp_path / "map.pgm").write_bytes(b"P5 garbage that is no image")
    with pytest.raises(MapFileError, match=r"map\.pgm: not a readable image"):
        OccupancyGrid.load(yml)
    yml.write_text("image: map.pgm\nresolution: 0.05\norigin: [0.0, zero, 0.0]\n")
    with pytest.raises(MapFileError, match=r"map\.yaml: bad value"):
        OccupancyGrid.load(yml)
    yml.write_text("image: [1\n")
    with pytest.raises(MapFileError, match=r"map\.yaml: not a YAML file"):
        OccupancyGrid.load(yml)
    with pytest.raises(IsADirectoryError):
        OccupancyGrid.load(tmp_path)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_a_fifo_as_map_image_or_log_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "map.pgm"
    os.mkfifo(fifo)
    yml = tmp_path / "map.yaml"
    yml.write_text("image: map.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n")
    outcome: list = []

    def attempt():
        for call in (lambda: OccupancyGrid.load(yml), lambda: read_carmen(fifo), lambda: read_log(fifo)):
            try:
                call()
            except OSError as exc:
                outcome.append(exc)

    t = threading.Thread(target=attempt, daemon=True)
    t.start()
    t.join(timeout=120)  # generous: the calls return at once, a regression blocks forever
    if t.is_alive():  # unblock the reader so the test run can go on, then fail
        with open(fifo, "wb"):
            pass
        pytest.fail("reading a FIFO blocked")
    assert len(outcome) == 3 and all("not a regular file" in str(e) for e in outcome)


def test_cli_one_line_errors(tmp_path, capsys):
    out = ["--no-window", "--out", str(tmp_path / "out")]
    cases = [
        (["replay", str(tmp_path)] + out, "is a directory"),
        (["replay", str(tmp_path / "missing.clf")] + out, "not found"),
    ]
    clf = tmp_path / "huge.clf"
    clf.write_text(FLASER.format(t=1.0) + "\n" + FLASER.format(t=1e308) + "\n")
    cases.append((["replay", str(clf)] + out, r"huge.clf:2: FLASER: the time stamp"))
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("scan:\n  deskew: 'false'\n")
    cases.append((["replay", str(clf), "--config", str(cfg)] + out, "scan.deskew must be a boolean"))
    lm = tmp_path / "bad.lmlog"
    lm.write_bytes(MAGIC + _chunk(b"HEAD", b"[" * 100000))
    cases.append((["replay", str(lm)] + out, "bad.lmlog: the header"))
    for argv, expected in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1, err
        assert err[0].startswith("lidarmap replay: error: ") and expected in err[0], err[0]
    with pytest.raises(SystemExit) as info:
        main(["replay", str(clf), "--max-scans", "-5"] + out)
    assert info.value.code == 2
    assert "--max-scans: expected a whole number >= 1, got -5" in capsys.readouterr().err


# ---------------------------------------------------------------- 7. one error family


def test_one_error_family():
    assert lidarmap.Error is Error
    assert lidarmap.io.LogFormatError is lidarmap.log.LogFormatError is lidarmap.LogFormatError
    for cls, builtin in (
        (LogFormatError, ValueError),
        (LogLimitError, ValueError),
        (ConfigError, ValueError),
        (ArgumentError, ValueError),
        (ArgumentTypeError, TypeError),
        (NumericalError, ValueError),
        (MapFileError, ValueError),
        (LinkError, OSError),
    ):
        assert issubclass(cls, Error) and issubclass(cls, builtin), cls
    e = LogFormatError("a.clf", 3, "bad")
    assert str(e) == "a.clf:3: bad" and (e.path, e.line, e.message) == ("a.clf", 3, "bad")
    assert str(LogFormatError("whole message")) == "whole message"
    # the core's errors arrive as the family's
    with pytest.raises(ArgumentError):
        lidarmap._core.PoseGraph().fix(5)
    with pytest.raises(NumericalError):
        EKF().predict(1e308, 0.0, 1e10)
