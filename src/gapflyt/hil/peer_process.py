"""Run a loopback peer in its own process and talk to it: start, control, records, stop.

The peer runs in a fresh process (``forkserver`` where the platform has it,
else ``spawn``: nothing of the client's threads or sockets is inherited; the
fork server has the peer modules imported already, so a peer starts in a
fraction of the import time), binds 127.0.0.1 only, and reports its ports when it is
ready. The harness then asks it over a pipe for its records or to pause its
state stream or mute the link. :meth:`PeerProcess.stop` stops it and, if it
does not exit in time, terminates and then kills it; the peer also exits when
its harness goes (the pipe closes).

Example::

    with PeerProcess("tello", TelloPeerConfig()) as peer:
        vehicle = TelloVehicle(TelloConfig(address="127.0.0.1", command_port=peer.ports["command"],
                                           local_host="127.0.0.1", state_port=0, video_port=None))
        ...
        rc = peer.records(kinds=("rc",))
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable

from gapflyt._shared.validation import check_choice, check_real
from gapflyt.errors import InvalidInputError

__all__ = ["PEER_KINDS", "PeerProcess"]

#: Kinds of peers.
PEER_KINDS = ("tello", "mavlink")
#: Modules the fork server imports once for all the peers it starts.
PEER_MODULES = ["gapflyt.hil.tello_peer", "gapflyt.hil.mavlink_peer", "gapflyt.hil.world"]


def _context():
    if "forkserver" in multiprocessing.get_all_start_methods():
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(PEER_MODULES)
        return context
    return multiprocessing.get_context("spawn")


def _build_peer(kind: str, config, dynamics_factory, renderer_factory, world_factory=None):
    world = None if world_factory is None else world_factory()
    dynamics = world.step if world is not None else None if dynamics_factory is None else dynamics_factory()
    renderer = world.render if world is not None else None if renderer_factory is None else renderer_factory()
    peer = _peer_class(kind)(config, dynamics, renderer)
    peer.reporter = None if world is None else world.report
    return peer


def _peer_class(kind: str):
    if kind == "tello":
        from gapflyt.hil.tello_peer import TelloPeer

        return TelloPeer
    from gapflyt.hil.mavlink_peer import MavlinkPeer

    return MavlinkPeer


def _peer_main(kind, config, dynamics_factory, renderer_factory, world_factory, pipe) -> None:
    """The peer process: build, start, report the ports, answer requests until told to stop."""
    peer = _build_peer(kind, config, dynamics_factory, renderer_factory, world_factory)
    peer.start()
    pipe.send(("ready", peer.ports))
    try:
        while True:
            try:
                name, arguments = pipe.recv()
            except (EOFError, OSError):
                break
            if name == "stop":
                break
            try:
                pipe.send(("ok", peer.control(name, **arguments)))
            except Exception as exc:  # the harness raises it; the peer keeps serving
                pipe.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        peer.close()


class PeerProcess:
    """A loopback peer in its own process (see the module notes).

    Parameters
    ----------
    kind : {"tello", "mavlink"}
    config : TelloPeerConfig or MavlinkPeerConfig
    dynamics_factory, renderer_factory : callable, optional
        Picklable callables returning the hooks (:mod:`gapflyt.hil.hooks`).
    world_factory : callable, optional
        Picklable callable returning an object with ``step`` (the dynamics),
        ``render`` (the renderer) and ``report()`` (the referee's verdict, the
        ``report`` request): a :class:`gapflyt.hil.world.SimulatedWorld`. It replaces both hooks.
    start_timeout_s : float
        Longest wait for the peer to be ready, seconds.
    """

    def __init__(self, kind: str, config, dynamics_factory: Callable | None = None,
                 renderer_factory: Callable | None = None, start_timeout_s: float = 30.0, *,
                 world_factory: Callable | None = None):
        self.kind = check_choice(kind, "kind", PEER_KINDS)
        self.config = config
        self._factories = (dynamics_factory, renderer_factory, world_factory)
        self.start_timeout_s = check_real(start_timeout_s, "start_timeout_s", 0.0, low_open=True)
        self.ports: dict[str, int] = {}
        self._process = None
        self._pipe = None

    def start(self) -> "PeerProcess":
        context = _context()
        self._pipe, child = context.Pipe()
        self._process = context.Process(target=_peer_main, args=(self.kind, self.config, *self._factories, child),
                                        daemon=True, name=f"gapflyt-{self.kind}-peer")
        self._process.start()
        child.close()
        if not self._pipe.poll(self.start_timeout_s):
            self.stop()
            raise TimeoutError(f"the {self.kind} peer was not ready within {self.start_timeout_s:g} s")
        _, self.ports = self._pipe.recv()
        return self

    def request(self, name: str, timeout_s: float = 5.0, **arguments):
        """Ask the peer: ``records``, ``pause_state``, ``resume_state``, ``mute``, ``unmute``, ``netem`` (``config=``),
        ``vehicle``, ``report`` (the world's verdict)."""
        if self._pipe is None:
            raise InvalidInputError("the peer is not running: call start() first")
        self._pipe.send((name, arguments))
        if not self._pipe.poll(timeout_s):
            raise TimeoutError(f"the {self.kind} peer did not answer {name!r} within {timeout_s:g} s")
        status, value = self._pipe.recv()
        if status != "ok":
            raise InvalidInputError(f"the {self.kind} peer refused {name!r}: {value}")
        return value

    def records(self, kinds: tuple[str, ...] | None = None) -> list[tuple[float, str, tuple]]:
        """What the peer received: ``(arrival time, kind, values)``, in order."""
        return self.request("records", kinds=kinds)

    def stop(self, timeout_s: float = 3.0) -> None:
        """Stop the peer; terminate, then kill it if it does not exit within `timeout_s`."""
        if self._process is None:
            return
        try:
            self._pipe.send(("stop", {}))
        except (OSError, BrokenPipeError):
            pass
        self._process.join(timeout_s)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(1.0)
        if self._process.is_alive():
            self._process.kill()
            self._process.join(1.0)
        self._pipe.close()
        self._process = self._pipe = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
