"""Network emulation for loopback links: latency, jitter and packet loss on every datagram, seeded.

A :class:`NetemSocket` wraps the UDP socket of one end of a link (the
loopback peer's, so the client is the unchanged real-vehicle code) and
impairs every datagram in both directions, like Linux ``netem`` on an
interface: each one is dropped with probability ``loss`` or delivered after
``latency_ms`` plus a normal jitter of standard deviation ``jitter_ms`` (cut
at zero). As with netem, jitter larger than the gap between datagrams
reorders them. Each direction draws from its own seeded stream, so a run
repeats datagram by datagram for the same traffic.
"""

from __future__ import annotations

import heapq
import itertools
import queue
import random
import select
import socket
import threading
import time
from dataclasses import dataclass

from gapflyt._shared.validation import check_integer, check_real

__all__ = ["NetemConfig", "NetemSocket"]

#: Largest UDP payload, bytes.
MAX_DATAGRAM_BYTES = 65_507
#: Longest the delivery thread sleeps when nothing is pending, seconds.
IDLE_WAIT_S = 0.05


@dataclass(frozen=True)
class NetemConfig:
    """Impairment of a link.

    Parameters
    ----------
    latency_ms : float
        Mean one-way delay added to each datagram, milliseconds, in [0, 10000].
    jitter_ms : float
        Standard deviation of the delay, milliseconds, in [0, 10000].
    loss : float
        Probability that a datagram is dropped, in [0, 1).
    seed : int
        Seed of the random draws (>= 0).
    """

    latency_ms: float = 0.0
    jitter_ms: float = 0.0
    loss: float = 0.0
    seed: int = 0

    def __post_init__(self):
        object.__setattr__(self, "latency_ms", check_real(self.latency_ms, "latency_ms", 0.0, 10_000.0))
        object.__setattr__(self, "jitter_ms", check_real(self.jitter_ms, "jitter_ms", 0.0, 10_000.0))
        object.__setattr__(self, "loss", check_real(self.loss, "loss", 0.0, 1.0, high_open=True))
        object.__setattr__(self, "seed", check_integer(self.seed, "seed", 0))

    def delay_s(self, rng: random.Random) -> float | None:
        """Delay of one datagram, seconds; None when it is dropped."""
        if self.loss > 0.0 and rng.random() < self.loss:
            return None
        jitter = rng.gauss(0.0, self.jitter_ms) if self.jitter_ms > 0.0 else 0.0
        return max(0.0, self.latency_ms + jitter) / 1000.0


class NetemSocket:
    """A bound UDP socket whose datagrams, both ways, pass an impaired link (see the module notes).

    Parameters
    ----------
    sock : socket.socket
        A bound UDP socket; the wrapper owns it from now on.
    config : NetemConfig

    Attributes
    ----------
    delivered, dropped : dict
        Datagram counts per direction, ``"out"`` and ``"in"``.
    """

    def __init__(self, sock: socket.socket, config: NetemConfig | None = None):
        self.config = config if config is not None else NetemConfig()
        self._socket = sock
        self._socket.setblocking(False)
        self._rng = {"out": random.Random(2 * self.config.seed), "in": random.Random(2 * self.config.seed + 1)}
        self.delivered = {"out": 0, "in": 0}
        self.dropped = {"out": 0, "in": 0}
        self._pending: list[tuple[float, int, str, bytes, tuple]] = []
        self._order = itertools.count()
        self._lock = threading.Lock()
        self._inbox: queue.Queue[tuple[bytes, tuple]] = queue.Queue()
        # Outgoing datagrams wake the delivery thread through this pair.
        self._wake_reader, self._wake_writer = socket.socketpair()
        self._wake_reader.setblocking(False)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="netem", daemon=True)
        self._thread.start()

    def reconfigure(self, config: NetemConfig) -> None:
        """Impair the datagrams from now on with `config` (its seed restarts both streams)."""
        with self._lock:
            self.config = config
            self._rng = {"out": random.Random(2 * config.seed), "in": random.Random(2 * config.seed + 1)}

    def getsockname(self):
        return self._socket.getsockname()

    def sendto(self, data: bytes, address) -> None:
        """Send `data` to `address` through the impaired link (never blocks)."""
        self._schedule("out", bytes(data), tuple(address))

    def recvfrom(self, timeout_s: float) -> tuple[bytes, tuple] | None:
        """The next datagram that has passed the link, ``(data, sender)``; None after `timeout_s`."""
        try:
            return self._inbox.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def close(self) -> None:
        self._stop.set()
        self._wake_writer.send(b"x")
        self._thread.join(timeout=1.0)
        for sock in (self._socket, self._wake_reader, self._wake_writer):
            sock.close()

    def _schedule(self, direction: str, data: bytes, address: tuple) -> None:
        with self._lock:
            delay = self.config.delay_s(self._rng[direction])
            if delay is None:
                self.dropped[direction] += 1
                return
            heapq.heappush(self._pending, (time.monotonic() + delay, next(self._order), direction, data, address))
        if direction == "out":
            try:
                self._wake_writer.send(b"x")
            except OSError:
                pass

    def _run(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                wait = IDLE_WAIT_S if not self._pending else self._pending[0][0] - time.monotonic()
            try:
                readable, _, _ = select.select([self._socket, self._wake_reader], [], [], max(0.0, wait))
            except (OSError, ValueError):
                return
            if self._wake_reader in readable:
                try:
                    self._wake_reader.recv(4096)
                except BlockingIOError:
                    pass
            while self._socket in readable:
                try:
                    data, sender = self._socket.recvfrom(MAX_DATAGRAM_BYTES)
                except (BlockingIOError, ConnectionRefusedError):
                    break
                except OSError:
                    return
                self._schedule("in", data, sender)
            self._deliver_due(time.monotonic())

    def _deliver_due(self, now: float) -> None:
        while True:
            with self._lock:
                if not self._pending or self._pending[0][0] > now:
                    return
                _, _, direction, data, address = heapq.heappop(self._pending)
            if direction == "in":
                self._inbox.put((data, address))
            else:
                try:
                    self._socket.sendto(data, address)
                except OSError:
                    # An end that has gone (its port closed) loses the datagram, as on a real link.
                    self.dropped[direction] += 1
                    continue
            self.delivered[direction] += 1
