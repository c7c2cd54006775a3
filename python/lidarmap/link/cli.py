"""The live commands of the ``lidarmap`` CLI: ``run``, ``teleop`` and ``sim-robot``.

``add_link_commands(subparsers)`` registers them on the main CLI's argparse subparsers;
each handler takes the parsed arguments and returns the exit status. ``python -m
lidarmap.link`` runs them on their own.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from typing import List, Optional

from ..config import PRESETS
from ._run import _open_link, run_command

__all__ = ["add_link_commands", "main"]
# ``run``'s handler is in ._run; ``teleop``'s and ``sim-robot``'s are short and stay here.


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
    p.add_argument("--preset", default="default", choices=PRESETS, help="mapper preset (default: %(default)s)")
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
