"""Driving while mapping: keys to the thesis's commands, from the live window or the terminal.

Arrow keys or WASD: ``up``/``w`` 1 forward, ``down``/``s`` 2 backward, ``left``/``a`` 3
turn left, ``right``/``d`` 4 turn right; space or Esc 0 stop. :class:`KeyDriver` sends the
command a key stands for (the link keeps it alive with heartbeats until the next one);
:class:`TerminalKeys` reads keys from a terminal without waiting (``lidarmap run
--no-window``); the live window hands its keys to the driver itself.

>>> KEY_CODES["w"], KEY_CODES["left"], KEY_CODES[" "]
(1, 3, 0)
"""

from __future__ import annotations

import os
import select
import sys
import time
from typing import Callable, List, Optional

from .wire import DISCRETE_COMMANDS

__all__ = ["KEY_CODES", "KeyDriver", "TerminalKeys"]

#: Key name (matplotlib's and the terminal's) -> thesis command.
KEY_CODES = {
    "up": 1,
    "w": 1,
    "down": 2,
    "s": 2,
    "left": 3,
    "a": 3,
    "right": 4,
    "d": 4,
    " ": 0,
    "space": 0,
    "escape": 0,
    "esc": 0,
}
_NAMES = dict(enumerate(DISCRETE_COMMANDS))  # the firmware's names, by code
_ESCAPES = {
    "[A": "up",
    "[B": "down",
    "[C": "right",
    "[D": "left",
    "OA": "up",
    "OB": "down",
    "OC": "right",
    "OD": "left",
}


class KeyDriver:
    """Sends the command of each driving key to ``link`` (a :class:`~lidarmap.link.RobotLink`).

    :attr:`last` is the last command sent, in words with its age (for the window's caption);
    a command the link could not send (disconnected) says so. Other keys are ignored.
    """

    def __init__(self, link, clock: Callable[[], float] = time.monotonic):
        self.link = link
        self._clock = clock
        self._last: Optional[tuple] = None  # (code, time s, sent)

    def press(self, key: str) -> Optional[int]:
        """Send the command ``key`` stands for; returns it (None for any other key)."""
        code = KEY_CODES.get(key.lower() if len(key) == 1 else key)
        if code is None:
            return None
        try:
            sent = bool(self.link.command(code))
        except ConnectionError:  # closed while the key was on its way
            sent = False
        self._last = (code, self._clock(), sent)
        return code

    @property
    def last(self) -> str:
        """The last command, e.g. ``"forward (1) 2.5 s ago"``, or ``"none"``."""
        if self._last is None:
            return "none"
        code, t, sent = self._last
        text = f"{_NAMES[code]} ({code}) {self._clock() - t:.1f} s ago"
        if not sent:
            return text + ", not sent: disconnected"
        if getattr(self.link, "observer", False):
            return text + ", refused: another client drives the robot"
        return text


class TerminalKeys:
    """Keys from a terminal, read without waiting: a context manager that puts ``stream``
    (stdin) in cbreak mode and gives it back as it was. :meth:`read` returns the key names
    typed since the last call (arrows as ``up``... , Esc as ``esc``, others as characters)."""

    def __init__(self, stream=None):
        self.stream = sys.stdin if stream is None else stream
        self._saved = None

    def __enter__(self) -> "TerminalKeys":
        import termios
        import tty

        fd = self.stream.fileno()
        self._saved = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        return self

    def __exit__(self, *exc) -> None:
        import termios

        if self._saved is not None:
            termios.tcsetattr(self.stream.fileno(), termios.TCSADRAIN, self._saved)
            self._saved = None

    def read(self) -> List[str]:
        """The keys waiting on the terminal (none: an empty list)."""
        fd = self.stream.fileno()
        data = b""
        while select.select([fd], [], [], 0.0)[0]:
            chunk = os.read(fd, 64)
            if not chunk:
                break
            data += chunk
        return parse_keys(data.decode("utf-8", errors="replace"))


def parse_keys(text: str) -> List[str]:
    """Key names in terminal input: ``"\\x1b[A"`` is ``up`` (and so on), a lone Esc ``esc``."""
    keys, i = [], 0
    while i < len(text):
        if text[i] == "\x1b":
            name = _ESCAPES.get(text[i + 1 : i + 3])
            keys.append(name or "esc")
            i += 3 if name else 1
        else:
            keys.append(text[i])
            i += 1
    return keys
