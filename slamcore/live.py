"""The live view: a run's log stream served over the Foxglove WebSocket protocol while it runs (`slamcore run
--live`), with the optional `foxglove-sdk` package (`pip install 'slamcore[live]'`).

`LiveServer` is a destination of the recorder's stream (`slamcore.record.transport`), so a viewer gets the
channels, schemas, encodings and messages run.mcap holds, encoded once; metadata and attachments stay the file's.
Every channel the run can write is advertised when the server starts, so a viewer subscribes before the first
message; a latched channel's messages are kept and sent again to each new subscriber of it. The server also holds
the run to the viewer: `wait_for_viewer` (before the first step is published) and `realtime` pacing (`pace`)."""

from __future__ import annotations

import os
import re
import socket
import sys
import threading
import time
from typing import Any

from slamcore.errors import ConfigError, install_hint, one_line
from slamcore.record.transport import Channel, Destination
from slamcore.signals import RECEIVED

INSTALL = install_hint("live")
DEFAULT_HOST, DEFAULT_PORT = "127.0.0.1", 8765  # loopback only, and Foxglove's default port
SETTLE_S = 0.2  # after a viewer's first subscription, for the rest of its panels' subscriptions to arrive
SLICE_S = 0.05  # a wait or a pacing sleep looks for a stop signal (Ctrl-C) this often
RELEASE_S = 2.0  # the most a stopped server's port is waited for


def require_sdk() -> Any:
    """The foxglove-sdk module, or one line saying how to install it (ConfigError, exit 2)."""
    try:
        import foxglove
    except ImportError:
        raise ConfigError(f"the live view (--live) needs the foxglove-sdk package: {INSTALL}") from None
    return foxglove


def parse_address(text: str) -> tuple[str, int]:
    """`HOST:PORT` (`[::1]:8765` for an IPv6 address) or `PORT` alone (on loopback); a bad one is one line."""
    m = re.fullmatch(r"(?:(\[[0-9A-Fa-f:.]+\]|[^\s:\[\]]+):)?(\d+)", text.strip())
    if m is None and (text.endswith((".yaml", ".yml", ".mcap")) or os.path.exists(text)):
        raise ConfigError(f"--live took {text!r} as its HOST:PORT; put --live after the config or the log, or give "
                          "it an address (--live 127.0.0.1:8765)")
    if m is None:
        raise ConfigError(f"--live {text!r}: give HOST:PORT (e.g. 127.0.0.1:8765; port 0 picks a free one) or a "
                          "port alone")
    if int(m.group(2)) > 65535:
        raise ConfigError(f"--live {text!r}: port {int(m.group(2))} is out of range; give a port from 0 to 65535 "
                          "(0 picks a free one)")
    host = m.group(1) or DEFAULT_HOST
    return host.strip("[]"), int(m.group(2))


def check_address(host: str, port: int) -> None:
    """Before the run touches its output folder: `host` resolves and `port` is free there (port 0: any is), else
    one line (ConfigError, exit 2), so a live view that cannot start leaves a previous run's folder as it was."""
    try:
        socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except OSError as exc:
        raise ConfigError(f"--live {host}:{port}: the host does not resolve ({exc.strerror}); name this machine's "
                          "address, or leave HOST out for loopback") from None
    if port and not _port_free(host, port):
        raise ConfigError(f"--live {host}:{port}: cannot serve the live view there (the port is in use or the "
                          "address is not this machine's); name another HOST:PORT (port 0 picks a free one)")


def url(host: str, port: int) -> str:
    return f"ws://[{host}]:{port}" if ":" in host else f"ws://{host}:{port}"


def _stopped(before: int) -> bool:
    """Whether a stop signal (Ctrl-C, SIGTERM, SIGHUP) came since `before` signals had: a wait then ends, and
    the run stops after the step it is in (`slamcore.run.StopRequests`)."""
    return len(RECEIVED) > before


class LiveServer(Destination):
    """A Foxglove WebSocket server on `host:port` (port 0: a free one) with a context of its own, serving one
    run's stream. Its URL is printed on stderr. A client that connects, disconnects or falls behind (the sdk
    drops its oldest messages) changes nothing in the run; `close` stops the server and frees the port."""

    eager = True

    def __init__(self, host: str, port: int, realtime: bool = False, wait_for_viewer: bool = False):
        foxglove = require_sdk()
        self.foxglove = foxglove
        self.context = foxglove.Context()
        self.channels: dict[str, Any] = {}
        self.latched: dict[str, list[tuple[int, bytes]]] = {}
        self.subscribed = threading.Event()
        self.realtime, self.wait_for_viewer = realtime, wait_for_viewer
        self.start: tuple[float, float] | None = None  # (wall clock, log time) of the first step published
        try:
            self.server = foxglove.start_server(name="slamcore", host=host, port=port, context=self.context,
                                                server_listener=_listener(self))
        except RuntimeError as exc:
            reason = str(exc).removeprefix("FoxgloveError: ")
            raise ConfigError(f"--live {host}:{port}: cannot serve the live view there ({reason}); name another "
                              "HOST:PORT (port 0 picks a free one)") from None
        self.host, self.port = host, self.server.port
        self.url = url(host, self.port)
        print(one_line(f"slamcore: live view on {self.url} (Foxglove: Open connection, Foxglove WebSocket)"),
              file=sys.stderr, flush=True)

    def subscribed_to(self, topic: str) -> None:
        """A viewer subscribed to `topic` (on the sdk's thread): a latched channel's messages go out again."""
        self.subscribed.set()
        for log_time, data in list(self.latched.get(topic, ())):
            self.channels[topic].log(data, log_time=log_time)

    def add_channel(self, channel: Channel) -> None:
        schema = self.foxglove.Schema(name=channel.schema_name, encoding=channel.schema_encoding, data=channel.schema)
        self.channels[channel.topic] = self.foxglove.Channel(channel.topic, schema=schema,
                                                             message_encoding=channel.message_encoding,
                                                             context=self.context)
        if channel.latched:
            self.latched[channel.topic] = []

    def add_message(self, topic: str, log_time: int, data: bytes, sequence: int) -> None:
        if topic in self.latched:
            self.latched[topic].append((log_time, data))
        self.channels[topic].log(data, log_time=log_time)

    def pace(self, t: float) -> None:
        """Before a step at log time `t` is published: the first waits for a viewer (`wait_for_viewer`); under
        `realtime` each waits until the wall clock since the first step is published has reached `t` minus the
        first step's log time. A stop signal ends the wait (the step is published, then the run stops)."""
        signals = len(RECEIVED)
        if self.start is None:
            if self.wait_for_viewer and not self.subscribed.is_set():
                print(f"slamcore: waiting for a viewer to subscribe on {self.url} (Ctrl-C stops)", file=sys.stderr,
                      flush=True)
                while not self.subscribed.wait(SLICE_S):
                    if _stopped(signals):
                        break
                else:
                    time.sleep(SETTLE_S)
            self.start = (time.monotonic(), t)
            return
        if self.realtime:
            due = self.start[0] + (t - self.start[1])
            while not _stopped(signals) and (left := due - time.monotonic()) > 0:
                time.sleep(min(left, SLICE_S))

    def close(self) -> None:
        """Stop the server and wait (up to RELEASE_S) until its port is free again; a second call does nothing."""
        server, self.server = getattr(self, "server", None), None
        if server is not None:
            for channel in self.channels.values():
                channel.close()
            server.stop()  # the sdk lets go of the socket on its own thread, a moment later
            deadline = time.monotonic() + RELEASE_S
            while not _port_free(self.host, self.port) and time.monotonic() < deadline:
                time.sleep(0.01)


def _port_free(host: str, port: int) -> bool:
    """Whether a server could listen on host:port now (as the sdk's does, with SO_REUSEADDR)."""
    try:
        family, kind, proto, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
        with socket.socket(family, kind, proto) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind(address)
            s.listen()
    except OSError:
        return False
    return True


def _listener(server: LiveServer) -> Any:
    """The sdk's server listener (its other callbacks the protocol's defaults): subscriptions to `server`."""
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        def on_subscribe(self, client: Any, channel: Any) -> None:
            server.subscribed_to(channel.topic)

    return Listener()
