"""The virtual robot's client connections: accepting them into the firmware's client slots,
reading what they send into the firmware, writing what it answers without ever blocking,
and dropping a client that closes, errs or stops reading. A part of
:class:`lidarmap.link.SimRobotServer`; the state it uses is set up there."""

from __future__ import annotations

import logging
import socket
import time

_log = logging.getLogger("lidarmap.link.server")

#: Bytes that may wait for a slow client before it is dropped.
MAX_OUTBOX = 1 << 20
_SNDBUF = 64 * 1024  # bytes of kernel buffer per client: a stalled one is seen early
_RECV = 65536


class _Client:
    """One connection: its slot in the firmware, its socket, what waits to be sent, and when
    it last made progress."""

    def __init__(self, slot: int, sock: socket.socket, now: float, name: str):
        self.slot, self.sock, self.name = slot, sock, name
        self.outbox = bytearray()
        self.last_progress = now  # wall-clock time output last drained (or the connection began)


class ClientSockets:
    """The connections' side of :class:`~lidarmap.link.SimRobotServer` (a mixin: ``_robot``,
    ``_clients``, ``_listener``, ``_lock``, ``_counts`` and ``send_timeout`` are the server's)."""

    def _serve(self, client: _Client, readable: bool, writable: bool) -> None:
        """One client's turn; any error ends this client only."""
        try:
            if readable:
                try:
                    data = client.sock.recv(_RECV)
                except (BlockingIOError, InterruptedError):
                    data = None
                except OSError:  # reset
                    data = b""
                with self._lock:
                    if self._clients.get(client.slot) is client:
                        if data:
                            self._advance()
                            self._robot.receive(data, self._robot_us(), client.slot)
                            self._apply_motion()
                            self._collect_output()
                        elif data is not None:
                            self._drop(client, "closed by the client")
            if writable or client.outbox:
                with self._lock:
                    if self._clients.get(client.slot) is client:
                        self._flush(client)
        except Exception:
            _log.exception("virtual robot: error while serving a client; it is dropped")
            with self._lock:
                self._counts["client_errors"] += 1
                if self._clients.get(client.slot) is client:
                    self._drop(client, "error")

    def _accept(self) -> None:
        try:
            sock, peer = self._listener.accept()
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:  # e.g. out of file descriptors: the listener stays
            _log.warning("virtual robot: accept failed: %s", exc)
            return
        try:
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, _SNDBUF)
        except OSError:
            sock.close()
            return
        name = f"{peer[0]}:{peer[1]}" if isinstance(peer, tuple) else str(peer)
        with self._lock:
            slot = self._robot.free_slot()
            if slot < 0:  # every slot taken: the firmware's BUSY line, then the connection closes
                self._counts["busy_refusals"] += 1
                try:
                    sock.send(self._robot.busy_line())
                    sock.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                sock.close()
                return
            self._advance()
            self._clients[slot] = _Client(slot, sock, time.monotonic(), name)
            self._counts["clients"] += 1
            self._robot.connect(self._robot_us(), slot, name)
            self._apply_motion()
            self._collect_output()

    def _drop(self, client: _Client, why: str) -> None:
        """A client is gone: if it drove, the ESP32 stops the motors at once (PROTOCOL.md)."""
        if self._clients.get(client.slot) is not client:
            return
        del self._clients[client.slot]
        self._counts["dropped_clients"] += 1
        _log.debug("virtual robot: client %s dropped (%s)", client.name, why)
        try:
            client.sock.shutdown(socket.SHUT_RDWR)  # the FIN goes now
        except OSError:
            pass
        try:
            client.sock.close()
        except OSError:
            pass
        self._robot.disconnect(self._robot_us(), client.slot)
        self._apply_motion()

    def _collect_output(self) -> None:
        for client in list(self._clients.values()):
            data = self._robot.take_output(client.slot)
            if not data:
                continue
            client.outbox += data
            if len(client.outbox) > MAX_OUTBOX:
                self._counts["stalled_clients"] += 1
                self._drop(client, f"more than {MAX_OUTBOX} bytes waiting")

    def _flush(self, client: _Client) -> None:
        now = time.monotonic()
        while client.outbox:
            try:
                n = client.sock.send(memoryview(client.outbox)[:_RECV])
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self._drop(client, "send failed")
                return
            if n <= 0:
                break
            del client.outbox[:n]
            self._counts["bytes_sent"] += n
            client.last_progress = now
        if not client.outbox:
            client.last_progress = now
        elif now - client.last_progress > self.send_timeout:
            self._counts["stalled_clients"] += 1
            self._drop(client, f"output blocked for {self.send_timeout:g} s")
