"""Teleoperation as in the thesis: the arrow keys drive, Esc stops.

``up`` 1 forward, ``down`` 2 backward, ``left`` 3 turn left, ``right`` 4 turn right,
``esc`` (or space) 0 stop; ``q`` quits. A command holds until the next one (the link keeps
it alive with heartbeats); a stop is sent on the way out, whatever ends the loop (``q``,
the end of the keys, Ctrl-C or an error).
"""

from __future__ import annotations

from typing import Callable, Iterable, Iterator, Optional

__all__ = ["KEY_COMMANDS", "QUIT_KEYS", "curses_keys", "key_to_command", "teleop"]

#: Key name -> thesis command.
KEY_COMMANDS = {"up": 1, "down": 2, "left": 3, "right": 4, "esc": 0, "space": 0}
#: Keys that end teleoperation.
QUIT_KEYS = frozenset({"q"})


def key_to_command(key: Optional[str]) -> Optional[int]:
    """The command (0-4) a key stands for, or None for any other key (and for None, no key)."""
    if key is not None and not isinstance(key, str):
        raise TypeError(f"key must be a key name (str) or None, got {type(key).__name__}")
    return KEY_COMMANDS.get(key) if key is not None else None


def teleop(
    link, keys: Iterable[Optional[str]], *, on_step: Optional[Callable[[Optional[str], Optional[int]], None]] = None
) -> int:
    """Drive ``link`` (a :class:`~lidarmap.link.RobotLink`) from a source of key names.

    ``keys`` yields a key name per key press, or None when no key came within its poll
    period (the loop then only drains the link's received data, which nobody else reads
    here). ``on_step(key, command)`` is called after each item (for a display). Returns the
    number of commands sent; a stop is sent when the loop ends for any reason.
    """
    sent = 0
    try:
        for key in keys:
            if key in QUIT_KEYS:
                break
            code = key_to_command(key)
            if code is not None and link.command(code):
                sent += 1
            link.poll(0.0)
            if on_step is not None:
                on_step(key, code)
    finally:
        try:
            link.stop()
        except ConnectionError:  # the link was closed: closing it already stopped the robot
            pass
    return sent


def curses_keys(screen, period: float = 0.1) -> Iterator[Optional[str]]:
    """Key names from a curses screen: ``up``/``down``/``left``/``right``, ``esc``,
    ``space``, single characters; None after ``period`` s without a key."""
    import curses

    names = {
        curses.KEY_UP: "up",
        curses.KEY_DOWN: "down",
        curses.KEY_LEFT: "left",
        curses.KEY_RIGHT: "right",
        27: "esc",
        ord(" "): "space",
    }
    screen.keypad(True)
    screen.timeout(int(period * 1000))
    while True:
        c = screen.getch()
        if c == -1:
            yield None
        elif c in names:
            yield names[c]
        elif 0 <= c < 256:
            yield chr(c)
