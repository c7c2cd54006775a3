"""Keys that drive while mapping: names to commands, terminal escape sequences, what is shown."""

import os
import pty
import time

from lidarmap.link.drive import KEY_CODES, KeyDriver, TerminalKeys, parse_keys


class FakeLink:
    def __init__(self, connected=True, observer=False):
        self.sent, self.connected, self.observer = [], connected, observer

    def command(self, code):
        if not self.connected:
            return False
        self.sent.append(code)
        return True


def test_arrows_wasd_space_and_escape_are_the_thesis_commands():
    assert [KEY_CODES[k] for k in ("up", "w", "down", "s", "left", "a", "right", "d", " ", "escape")] == [
        1,
        1,
        2,
        2,
        3,
        3,
        4,
        4,
        0,
        0,
    ]
    assert parse_keys("\x1b[A\x1b[Dw \x1bq") == ["up", "left", "w", " ", "esc", "q"]


def test_the_driver_sends_and_says_what_happened():
    t = [0.0]
    link = FakeLink()
    driver = KeyDriver(link, clock=lambda: t[0])
    assert driver.last == "none"
    assert driver.press("W") == 1 and driver.press("x") is None and driver.press("escape") == 0
    assert link.sent == [1, 0]
    t[0] = 2.5
    assert driver.last == "stop (0) 2.5 s ago"
    link.observer = True
    driver.press("left")
    assert driver.last.endswith("refused: another client drives the robot")
    link.connected = False
    driver.press("d")
    assert driver.last.endswith("not sent: disconnected")


def test_terminal_keys_are_read_without_waiting():
    master, slave = pty.openpty()
    with os.fdopen(slave, "r") as stream, TerminalKeys(stream) as keys:
        assert keys.read() == []
        os.write(master, b"\x1b[Cs")
        got = []
        for _ in range(100):
            got += keys.read()
            if len(got) >= 2:
                break
            time.sleep(0.05)  # up to 5 s for the bytes to cross the pseudo-terminal
        assert got == ["right", "s"]
    os.close(master)
