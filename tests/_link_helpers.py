"""Helpers of the robot-link tests: a scripted fake robot on a loopback socket, bounded waits."""

import socket
import threading
import time

from lidarmap.link import RobotLink
from lidarmap.recording import Recording


def wait_until(predicate, timeout, period=0.01):
    """Poll ``predicate`` until it is true or ``timeout`` s pass; returns its last value."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value or time.monotonic() >= deadline:
            return value
        time.sleep(period)


def collect(link, seconds, until=None):
    """Poll ``link`` for ``seconds`` (or until ``until(recording so far)``); the concatenation."""
    parts = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        parts.append(link.poll(0.05))
        if until is not None and until(Recording.concatenate(parts)):
            break
    return Recording.concatenate(parts)


class FakeRobot:
    """A TCP server on 127.0.0.1 that runs ``script(sock)`` for each client it accepts, then
    closes the connection; what the client sent is kept in ``received``."""

    def __init__(self, script, clients=1):
        self._script = script
        self._clients = clients
        self.received = bytearray()
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.bind(("127.0.0.1", 0))
        self._listener.listen(1)
        self._listener.settimeout(5.0)
        self.port = self._listener.getsockname()[1]
        self.error = None
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self):
        try:
            for _ in range(self._clients):
                sock, _ = self._listener.accept()
                sock.settimeout(5.0)
                reader = threading.Thread(target=self._read, args=(sock,), daemon=True)
                reader.start()
                try:
                    self._script(sock)
                finally:
                    try:  # shutdown sends the FIN now and wakes the reader blocked in recv()
                        sock.shutdown(socket.SHUT_RDWR)
                    except OSError:
                        pass
                    sock.close()
                reader.join(1.0)
        except Exception as exc:  # reported by join()
            self.error = exc
        finally:
            self._listener.close()

    def _read(self, sock):
        try:
            while True:
                data = sock.recv(65536)
                if not data:
                    return
                self.received += data
        except OSError:
            return

    def join(self, timeout=5.0):
        self._thread.join(timeout)
        assert not self._thread.is_alive(), "the fake robot's script did not finish"
        if self.error is not None:
            raise self.error


def replay_to_link(script, protocol, samples, timeout=3.0):
    """A RobotLink (no reconnection) to a FakeRobot running ``script`` once: collects until
    ``samples`` LiDAR samples arrived, then waits for the robot to hang up. Returns the
    recording and the link's stats after the disconnection."""
    robot = FakeRobot(script)
    with RobotLink("127.0.0.1", robot.port, protocol=protocol, reconnect=False) as link:
        got = collect(link, timeout, until=lambda r: len(r.lidar) >= samples)
        robot.join()
        assert wait_until(lambda: not link.connected, 2.0)
        return got, link.stats()
