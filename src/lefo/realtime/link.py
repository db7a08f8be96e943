"""The authenticated datagram link of one endpoint: its UDP socket and everything per datagram.

Sending: encode, tag (HMAC-SHA-256 under the session key), count. Receiving: check
(:func:`lefo.realtime.packet.decode_into`), then the source address — pinned by the first
authentic datagram — and the replay window (:class:`lefo.realtime.packet.ReplayWindow`);
every refusal is counted in :class:`lefo.realtime.packet.PacketStats`, nothing refused is
handed on.
"""

from __future__ import annotations

import socket
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from ..features import N_FEATURES, OTHER_SIDE
from . import packet as pk

if TYPE_CHECKING:  # the config's module imports this one
    from .endpoint_config import EndpointConfig

__all__ = ["Link", "RECV_SIZE"]

RECV_SIZE = 2048  # larger than any valid packet, so oversize datagrams are seen (and dropped)


class Link:
    """The socket and everything per datagram: encode + tag, check, replay window, pinning."""

    def __init__(self, cfg: EndpointConfig, key: bytes | None) -> None:
        self.side, self.peer_side = cfg.side, OTHER_SIDE[cfg.side]
        self.key, self.session = key, cfg.session_id
        self.window = pk.ReplayWindow(cfg.replay_window)
        self.stats = pk.PacketStats()
        self.sbuf, self.rbuf = bytearray(pk.PACKET_SIZE), bytearray(RECV_SIZE)
        self.view = memoryview(self.sbuf)
        self.feat = np.zeros(N_FEATURES)
        self.counter = 0
        # (seq, flags, kind, update, ack, time_us) of the datagram receive() accepted
        self.last: tuple[int, int, int, int, int, int] = (0, 0, 0, -1, -1, 0)
        self.peer: tuple[str, int] = ("", 0)
        self.source: Any = None  # the peer's address, pinned by the first authentic datagram
        self.send_errors = self.recv_errors = 0
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)  # ride out scheduling stalls
        self.sock.bind((cfg.bind, cfg.port))
        self.sock.setblocking(False)

    def send(self, seq: int, time_us: int, features: np.ndarray | None, flags: int = 0, *, kind: int = pk.DATA,
             update: int | None = None, ack: int = -1) -> None:
        size = pk.encode_into(self.sbuf, self.side, seq, time_us, features, flags, session=self.session,
                              counter=self.counter, key=self.key, kind=kind, update=update, ack=ack)
        self.counter += 1
        try:
            self.sock.sendto(self.view[:size], self.peer)
        except OSError:  # peer gone (ICMP port unreachable) or buffer full: keep ticking
            self.send_errors += 1

    def receive(self) -> int:
        """The next authentic datagram's status: OK (fields in ``last``), -1 when none is waiting."""
        while True:
            try:
                nbytes, source = self.sock.recvfrom_into(self.rbuf)
            except (BlockingIOError, InterruptedError):
                return -1
            except OSError:  # e.g. ECONNREFUSED from an earlier send: an error, not a packet
                self.recv_errors += 1
                return -1
            status, seq, time_us, flags, counter, kind, update, ack = pk.decode_into(self.rbuf, nbytes, self.peer_side, self.feat,
                                                            session=self.session, key=self.key)
            if status != pk.OK:
                self.stats.count(status)
                continue
            if self.source is not None and source != self.source:
                self.stats.rejected["wrong_source"] += 1
                continue
            if not self.window.accept(counter):
                self.stats.rejected["replayed"] += 1
                continue
            self.source = source
            self.last = (seq, flags, kind, update, ack, time_us)
            return pk.OK

    def close(self) -> None:
        """Say BYE (a header-only datagram, best effort) and close the socket."""
        try:
            self.send(0, time.perf_counter_ns() // 1000, None, pk.FLAG_BYE, kind=pk.KEEPALIVE)
        finally:
            self.sock.close()
