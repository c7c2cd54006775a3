"""``lidarmap run``: live mapping from the robot's link or an X4 on a serial port, driven with the
keys, into ``--out`` (registered by :func:`lidarmap.link.cli.add_link_commands`)."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading


def _open_link(args):
    from .client import RobotLink

    host, port = args.connect
    return RobotLink(host, port, protocol=args.protocol, key=args.key, record=args.record)


def _fail(command: str, exc: BaseException) -> int:
    print(f"lidarmap {command}: error: {' '.join(str(exc).split())}", file=sys.stderr)
    return 2


@contextlib.contextmanager
def _stop_on_signals(stop: threading.Event):
    """While inside: SIGINT and SIGTERM set ``stop`` (the run ends the same way for both:
    outputs and the recording saved); the handlers before are put back after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


def _warm_up_plotting() -> None:
    """Import matplotlib (for map.png) in the background while the run goes on: on a busy
    machine the import takes seconds, which the save at the end -- after a robot went away,
    or a SIGTERM -- should not have to wait for."""

    def load() -> None:
        try:
            import matplotlib

            if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg") and not (
                os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
            ):
                matplotlib.use("Agg")
            import matplotlib.pyplot  # noqa: F401

            from .. import plots  # noqa: F401
        except Exception:  # the save will say what is wrong
            pass

    threading.Thread(target=load, name="lidarmap run: matplotlib", daemon=True).start()


def _caption(source, driver) -> str:
    """The live window's line: link health and the last command."""
    s = source.stats()
    rtt = getattr(source, "round_trip", None)
    now = source.time() if hasattr(source, "time") else 1.0
    rate = s.get("lidar_samples", 0) / max(now, 1e-3)
    parts = [
        f"{rate:.0f} samples/s",
        f"dropped {s.get('dropped_bytes', 0)} B",
        "latency " + ("-" if rtt is None else f"{1e3 * rtt / 2:.1f} ms"),
        "connected" if getattr(source, "connected", True) else "DISCONNECTED",
    ]
    if driver is not None:
        parts.append(f"last command {driver.last}")
    return "   ".join(parts)


def run_command(args) -> int:
    """``lidarmap run``: live mapping into ``--out``, driven with the keys."""
    from ..config import MapperConfig
    from ..mapping.mapper import Mapper

    try:
        cfg = MapperConfig.from_yaml(args.config) if args.config else MapperConfig.preset(args.preset)
    except (OSError, ValueError) as exc:
        return _fail("run", exc)
    try:
        if args.connect is not None:
            source = _open_link(args)
            where = "%s:%d" % args.connect
        else:
            from .x4serial import X4Serial

            source = X4Serial(args.serial, record=args.record)
            where = args.serial
    except (ImportError, OSError, ValueError) as exc:  # no robot, a missing port, an existing --record file
        return _fail("run", exc)
    try:
        if args.continue_from is not None:
            from ..mapping.session import load_session

            mapper = load_session(args.continue_from, cfg if args.config else None)
        else:
            mapper = Mapper(cfg, start=(0.0, 0.0, 0.0))
    except (OSError, ValueError) as exc:
        source.close()
        return _fail("run", exc)
    try:
        summary = _map(args, source, mapper, where)
    finally:
        source.close()
    return _finish_run(args, source, mapper, summary, where)


def _map(args, source, mapper, where: str):
    """The live loop: the window or the terminal's keys, signals, the link watch."""
    from .drive import KeyDriver, TerminalKeys
    from .live import LinkWatch, LiveView, map_live

    driver = KeyDriver(source) if hasattr(source, "command") else None
    keys = None
    view = None
    rerun = args.viewer == "rerun" or args.save_rrd
    if rerun:  # Rerun shows the run as it maps; the keys come from the terminal
        from ..viz.rerun import LiveRerun

        view = LiveRerun(mapper, save=args.save_rrd, spawn=not args.no_window)
        _warm_up_plotting()
        if driver is not None and sys.stdin.isatty():
            keys = TerminalKeys()
    elif not args.no_window:
        view = LiveView(
            mapper, caption=lambda: _caption(source, driver), on_key=None if driver is None else driver.press
        )
    else:
        _warm_up_plotting()
        if driver is not None and sys.stdin.isatty():
            keys = TerminalKeys()
    stop = threading.Event()
    watch = LinkWatch(
        source,
        give_up=args.give_up,
        busy_after=min(5.0, args.give_up),
        status=lambda line: print(f"lidarmap run: {line}", file=sys.stderr, flush=True),
    )
    how = "arrows/WASD drive, space/Esc stop; " if driver is not None else ""
    print(f"lidarmap run: mapping from {where} (" + how + ("" if args.duration else "Ctrl-C ends") + ")", flush=True)
    with keys if keys is not None else contextlib.nullcontext(), _stop_on_signals(stop):
        step = None if keys is None else (lambda: [driver.press(k) for k in keys.read()])
        summary = map_live(source, mapper, duration=args.duration, view=view, stop=stop, watch=watch, on_step=step)
    if rerun:
        summary["rerun"] = view
    return summary


def _finish_run(args, source, mapper, summary, where: str) -> int:
    from ..errors import LinkError, RobotBusy, RobotUnreachable

    stats = source.stats()
    if summary["ended"] == "busy":
        return _fail("run", RobotBusy(f"the robot at {where} is busy: {summary['reason']}"))
    if mapper.stats.revolutions == 0:
        why = summary["reason"] or f"no LiDAR revolution from {where} in {summary['seconds']:.1f} s"
        err = RobotUnreachable if summary["ended"] == "gone" else LinkError
        return _fail("run", err(f"nothing to map: {why}" + (f"; recorded to {args.record}" if args.record else "")))
    from ..mapping.session import save_session

    args.out.mkdir(parents=True, exist_ok=True)
    mapper.save(args.out)
    save_session(mapper, args.out)
    if summary.get("rerun") is not None:  # logged live; the end of the run into the same recording
        from ..mapping.pipeline import MappingRun

        summary["rerun"].finish(MappingRun(mapper))
    print(
        f"lidarmap run: {summary['revolutions']} revolutions, {summary['lidar_samples']} samples in "
        f"{summary['seconds']:.1f} s; dropped {stats.get('dropped_bytes', 0)} bytes, "
        f"{stats.get('reconnects', 0)} reconnections; outputs in {args.out}"
    )
    if args.record is not None:
        print(f"lidarmap run: recorded to {args.record}")
    if summary["ended"] == "gone":
        return _fail("run", RobotUnreachable(f"{summary['reason']} ({where}): gave up; outputs saved in {args.out}"))
    return 0
