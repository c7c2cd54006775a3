"""The live commands of the ``lidarmap`` CLI: ``run``, ``teleop`` and ``sim-robot``.

``add_link_commands(subparsers)`` registers them on the main CLI's argparse subparsers;
each handler takes the parsed arguments and returns the exit status. ``python -m
lidarmap.link`` runs them on their own.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
from pathlib import Path
from typing import List, Optional

__all__ = ["add_link_commands", "main"]


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a TCP port 0-65535, got {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"expected a TCP port 0-65535, got {text!r}")
    return value


def _parse_connect(text: str):
    """``HOST:PORT`` -> (host, port); ValueError naming what is wrong."""
    from .client import parse_address

    return parse_address(text)


def _address(text: str):
    from .client import parse_address

    try:
        return parse_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _link_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--protocol",
        choices=("auto", "text", "framed"),
        default="auto",
        help="auto: frames if the robot answers a PING with frames, else the thesis's text lines",
    )
    p.add_argument("--key", help="pre-shared key of the robot (UTF-8 text, 1-64 bytes; framed protocol)")
    p.add_argument("--record", type=Path, metavar="LOG", help="write everything received to this lidarmap log")


def add_link_commands(subparsers) -> None:
    """Register ``run``, ``teleop`` and ``sim-robot`` on an argparse subparsers object."""
    _add_run(subparsers)
    _add_teleop(subparsers)
    _add_sim_robot(subparsers)


def _add_run(subparsers) -> None:
    p = subparsers.add_parser(
        "run",
        help="drive and map live: the robot (TCP) or an X4 on a serial port",
        description="Live mapping: the robot's stream (or an X4 on a USB-serial adapter) "
        "into the mapper, driven with the arrow keys or WASD (space/Esc: stop) "
        "in the window or, with --no-window, the terminal; writes the same "
        "outputs as demo into --out. Ctrl-C or SIGTERM ends it and saves.",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--connect", type=_address, metavar="HOST:PORT", help="the robot's address (thesis: port 80)")
    src.add_argument("--serial", metavar="PORT", help="an X4 on a serial port (128000 baud), e.g. /dev/ttyUSB0")
    _link_options(p)
    p.add_argument(
        "--out",
        type=Path,
        default=Path("out/run"),
        metavar="DIR",
        help="folder for map.pgm/yaml/png, trajectories (default: out/run)",
    )
    p.add_argument("--duration", type=_positive, metavar="S", help="stop after S seconds (default: at Ctrl-C)")
    p.add_argument(
        "--preset", default="default", choices=["default", "thesis"], help="mapper preset (default: %(default)s)"
    )
    p.add_argument("--config", type=Path, metavar="FILE", help="mapper configuration YAML (instead of --preset)")
    p.add_argument(
        "--no-window",
        action="store_true",
        help="do not show the map while it grows (the keys are then read from the terminal)",
    )
    p.add_argument(
        "--continue",
        dest="continue_from",
        type=Path,
        metavar="DIR",
        help="extend the session saved in DIR (session.lmsession) from its last pose",
    )
    p.add_argument(
        "--give-up",
        type=_positive,
        default=30.0,
        metavar="S",
        help="when the robot goes away, reconnect for S seconds, then save and exit (default 30)",
    )
    p.add_argument(
        "--viewer",
        choices=["matplotlib", "rerun"],
        default="matplotlib",
        help="rerun: the run in the Rerun viewer once it ends (extra 'viewer')",
    )
    p.add_argument("--save-rrd", metavar="FILE", help="with --viewer rerun: write a .rrd file instead")
    p.set_defaults(func=run_command)


def _add_teleop(subparsers) -> None:
    p = subparsers.add_parser(
        "teleop",
        help="drive the robot with the arrow keys (Esc stops, q quits)",
        description="Arrow keys: 1 forward, 2 backward, 3 left, 4 right; Esc or space: 0 "
        "stop; q quits. A stop is sent on exit and on Ctrl-C.",
    )
    p.add_argument("--connect", type=_address, required=True, metavar="HOST:PORT")
    _link_options(p)
    p.set_defaults(func=teleop_command)


def _add_sim_robot(subparsers) -> None:
    p = subparsers.add_parser(
        "sim-robot",
        help="the virtual robot behind a TCP server",
        description="Serve a simulated scenario as the robot's ESP32 would, in real time "
        "times --rate, bound to 127.0.0.1 unless --host says otherwise.",
    )
    p.add_argument("--scenario", required=True, help="a shipped scenario name or a scenario YAML file")
    p.add_argument("--port", type=_port, required=True, help="TCP port (0: any free port, printed)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument(
        "--protocol",
        choices=("text", "framed"),
        default="framed",
        help="text: the thesis's ESP32 program; framed: lidarmap's (text until the PC sends a frame)",
    )
    p.add_argument(
        "--rate",
        type=_positive,
        default=1.0,
        help="simulated seconds per second, 0.01-20 (default 1); the watchdog stays 500 ms of wall clock",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the simulation (default 0)")
    p.add_argument("--key", help="pre-shared key that motion commands must carry (UTF-8 text, 1-64 bytes)")
    p.add_argument("--duration", type=_positive, metavar="S", help="stop after S seconds (default: at Ctrl-C)")
    p.set_defaults(func=sim_robot_command)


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


def teleop_command(args) -> int:
    """``lidarmap teleop``: the arrow keys drive the robot."""
    import curses

    from .teleop import curses_keys, teleop

    if not sys.stdin.isatty():
        print("lidarmap teleop: needs a terminal (stdin is not a tty)", file=sys.stderr)
        return 2
    try:
        link = _open_link(args)
    except (OSError, ValueError) as exc:
        print(f"lidarmap teleop: {exc}", file=sys.stderr)
        return 1

    def session(screen) -> int:
        def show(key, code) -> None:
            s = link.stats()
            screen.erase()
            screen.addstr(0, 0, f"lidarmap teleop  {link.host}:{link.port}  protocol {link.protocol}")
            screen.addstr(1, 0, "arrows: drive   Esc/space: stop   q: quit")
            screen.addstr(
                3,
                0,
                f"last command {code if code is not None else '-'}   samples {s['lidar_samples']}   "
                f"dropped bytes {s['dropped_bytes']}   reconnects {s['reconnects']}",
            )
            if link.observer or link.refusal:
                screen.addstr(4, 0, link.refusal or "read-only: another client drives the robot (commands refused)")
            screen.refresh()

        show(None, None)
        return teleop(link, curses_keys(screen), on_step=show)

    try:
        curses.wrapper(session)
    except KeyboardInterrupt:
        pass  # teleop() has sent the stop
    finally:
        link.close()
    return 0


def sim_robot_command(args) -> int:
    """``lidarmap sim-robot``: serve a scenario until Ctrl-C, SIGTERM or --duration."""
    from ..sim import load_scenario
    from .server import SimRobotServer

    try:
        scenario = load_scenario(args.scenario)
        server = SimRobotServer(
            scenario.simulator(args.seed),
            host=args.host,
            port=args.port,
            protocol=args.protocol,
            rate=args.rate,
            key=args.key,
        )
        server.start()
    except OSError as exc:  # the port in use, an address not of this machine
        why = exc.strerror or str(exc)
        print(f"lidarmap sim-robot: error: cannot listen on {args.host}:{args.port}: {why}", file=sys.stderr)
        return 1
    except ValueError as exc:
        print(f"lidarmap sim-robot: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    done = threading.Event()
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, lambda *_: done.set())
    print(
        f"lidarmap sim-robot: scenario {scenario.name} on {server.address} ({args.protocol} protocol"
        f"{', key required' if args.key else ''}, rate {args.rate:g})",
        flush=True,
    )
    try:
        done.wait(args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    return 0


def main(argv: Optional[List[str]] = None) -> int:
    """``python -m lidarmap.link COMMAND ...``."""
    parser = argparse.ArgumentParser(prog="python -m lidarmap.link", description=__doc__.splitlines()[0])
    add_link_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)
