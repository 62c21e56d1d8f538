"""The live view (`cosim run --live`): the foxglove-sdk's WebSocket server, behind a relay that every
Foxglove-family client can talk to.

    live = LiveServer(port=8765)          # binds the port at once: a busy port is a CosimError
    live.start(log)                       # the SDK's server on the log's context, the relay in a thread
    live.wait_for_subscriber()            # --wait: until a client subscribes to a channel
    ...
    live.stop()                           # (McapLog.close() calls it)

Why a relay: foxglove-sdk 0.30's server accepts only the WebSocket subprotocol `foxglove.sdk.v1`;
Foxglove Studio's open-source releases, Lichtblick before 1.22.1 and @foxglove/ws-protocol's client
offer only `foxglove.websocket.v1` and get HTTP 400. Both names carry the same protocol. The relay
listens on the user's port and accepts a client that offers either; it opens a connection of its own
to the SDK's server (127.0.0.1, a free port) offering `foxglove.sdk.v1`, and forwards the frames both
ways byte for byte. Only the handshake's Sec-WebSocket-Protocol header is translated (the
Sec-WebSocket-Accept key does not depend on it) and Sec-WebSocket-Extensions is dropped (no
permessage-deflate), so that the relay can read the frames' headers. Reading them is what makes the
relay more than a proxy:

- Latched topics (`/events`): a client that subscribes gets every event logged so far ("run start",
  the first target) first, then the live ones (no duplicates: the ones it got live are not re-sent).
- A client that does not keep up: the relay reads the SDK's server at once (its own backlog is large,
  so the SDK never drops for it) and queues each client's frames. While a client is behind by up to
  `max_lag_s` (5 s; COSIM_LIVE_MAX_LAG_S) nothing is lost; past that, the oldest message data are
  dropped (control frames never). Whenever a client falls behind by more than a second, or loses
  messages, it is told by a status message (Foxglove shows it in its problems list) and the terminal
  gets a line with the counts, per topic; again when it has caught up or left.

Latency of the relay: a frame is forwarded as soon as it is read (a thread running asyncio). CPU:
18.5 us a message for the SDK's server and the relay together (measured with every topic subscribed,
README "Live").
"""

from __future__ import annotations

import asyncio
import collections
import errno
import json
import os
import socket
import struct
import sys
import threading
import time
from typing import Callable

from cosim.errors import CosimError

SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")   # the SDK's own first
SDK_SUBPROTOCOL = "foxglove.sdk.v1"
LATCHED_TOPICS = ("/events",)
MAX_LAG_S = 5.0        # a client further behind loses its oldest message data
STALL_S = 1.0          # a client this far behind is told
CAUGHT_UP_S = 0.2      # ... and told again when it is back within this
SDK_BACKLOG = 1 << 17  # the SDK server's queue for the relay's own connection (messages)
HIGH_WATER = 256 * 1024  # bytes handed to a client's socket before waiting for it
_OP_MESSAGE_DATA = 1


def _max_lag() -> float:
    text = os.environ.get("COSIM_LIVE_MAX_LAG_S")
    if not text:
        return MAX_LAG_S
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not 0.05 <= value <= 3600:
        raise CosimError(f"COSIM_LIVE_MAX_LAG_S: expected seconds in [0.05, 3600], got {text!r}")
    return value


def bind(host: str, port: int) -> socket.socket:
    """The listening socket of the relay, bound now (before anything is built): a busy port is one
    line naming it."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # TIME_WAIT only; never a listener
        sock.bind((host, port))
        sock.listen(64)
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise CosimError(f"--port {port}: address already in use on {host} (another `cosim run "
                             f"--live`?); choose another --port, or --port 0 for a free one") from None
        if exc.errno == errno.EACCES:
            raise CosimError(f"--port {port}: permission denied (ports below 1024 need privileges); "
                             f"choose another --port") from None
        raise CosimError(f"--port {port}: cannot listen on {host}: {exc.strerror or exc}") from None
    sock.setblocking(False)
    return sock


# ---------------------------------------------------------------------- frames
def _frame(opcode: int, payload: bytes) -> bytes:
    """A server-to-client frame (unmasked, final)."""
    n = len(payload)
    if n < 126:
        head = struct.pack("!BB", 0x80 | opcode, n)
    elif n < 1 << 16:
        head = struct.pack("!BBH", 0x80 | opcode, 126, n)
    else:
        head = struct.pack("!BBQ", 0x80 | opcode, 127, n)
    return head + payload


def _client_close() -> bytes:
    """A client-to-server close frame (masked, as a client's must be): code 1001, going away."""
    mask = os.urandom(4)
    return bytes([0x88, 0x80 | 2]) + mask + _unmask(struct.pack("!H", 1001), mask)


def _status(level: int, message: str, sid: str) -> bytes:
    return _frame(0x1, json.dumps({"op": "status", "level": level, "message": message, "id": sid}).encode())


def _split_frames(buf: bytearray):
    """Complete frames at the front of `buf`: yields (fin, opcode, header length, frame length)."""
    at, n = 0, len(buf)
    while at + 2 <= n:
        b0, b1 = buf[at], buf[at + 1]
        length, head = b1 & 0x7F, 2
        if length == 126:
            if at + 4 > n:
                break
            (length,) = struct.unpack_from("!H", buf, at + 2)
            head = 4
        elif length == 127:
            if at + 10 > n:
                break
            (length,) = struct.unpack_from("!Q", buf, at + 2)
            head = 10
        if b1 & 0x80:
            head += 4
        if at + head + length > n:
            break
        yield at, b0 & 0x80, b0 & 0x0F, head, head + length
        at += head + length


def _unmask(payload: bytes, mask: bytes) -> bytes:
    n = len(payload)
    key = (mask * (n // 4 + 1))[:n]
    return (int.from_bytes(payload, "little") ^ int.from_bytes(key, "little")).to_bytes(n, "little")


# ---------------------------------------------------------------------- one client
class _Client:
    def __init__(self, relay: LiveServer, number: int, peer: str, subprotocol: str, writer):
        self.relay, self.number, self.peer, self.subprotocol = relay, number, peer, subprotocol
        self.writer = writer
        self.queue: collections.deque = collections.deque()   # (t_enqueued, frame, sub_id or None)
        self.urgent: collections.deque = collections.deque()  # control frames kept while dropping
        self.queued_bytes = 0
        self.wake = asyncio.Event()
        self.subs: dict[int, int] = {}        # subscription id -> channel id
        self.latched: dict[int, set] = {}     # subscription id of a latched topic -> (time, data) delivered
        self.dropped: collections.Counter = collections.Counter()   # topic -> messages dropped
        self.late = 0                 # messages delivered more than STALL_S late (this stall)
        self.stalled_since: float | None = None
        self.max_lag = 0.0
        self.last_report = 0.0
        self.reported_drops = 0
        self.closed = False

    @property
    def name(self) -> str:
        return f"live client {self.number} ({self.peer}, {self.subprotocol})"

    def lag(self, now: float) -> float:
        return now - self.queue[0][0] if self.queue else 0.0

    def push(self, frame: bytes, sub: int | None, now: float) -> None:
        self.queue.append((now, frame, sub))
        self.queued_bytes += len(frame)
        limit = self.relay.max_lag_s
        while self.queue and now - self.queue[0][0] > limit:
            t, old, osub = self.queue.popleft()
            self.queued_bytes -= len(old)
            if osub is None:
                self.urgent.append((t, old, None))
            else:
                self.dropped[self.relay.topic_of_sub(self, osub)] += 1
        self._watch(now)
        self.wake.set()

    def push_urgent(self, frame: bytes) -> None:
        self.urgent.append((time.monotonic(), frame, None))
        self.wake.set()

    def _watch(self, now: float) -> None:
        lag = self.lag(now)
        self.max_lag = max(self.max_lag, lag)
        drops = sum(self.dropped.values())
        if self.stalled_since is None and lag > STALL_S:
            self.stalled_since = now - lag
            self.late = 0
            text = (f"{self.name} fell {lag:.1f} s behind the run (not reading); its messages are held "
                    f"for up to {self.relay.max_lag_s:g} s, then the oldest are dropped")
            self.relay.say(text)
            self.push_urgent(_status(1, f"turtle-cosim: this connection fell {lag:.1f} s behind the live "
                                        f"run; messages are held for up to {self.relay.max_lag_s:g} s, "
                                        f"then the oldest are dropped (the .mcap log keeps them all)",
                                     "turtle-cosim-lag"))
            self.last_report = now
        if drops > self.reported_drops and now - self.last_report >= 1.0:
            self._report_drops("so far")
            self.last_report = now

    def _counts(self) -> str:
        return ", ".join(f"{t} {n}" for t, n in sorted(self.dropped.items()))

    def _report_drops(self, when: str) -> None:
        drops = sum(self.dropped.values())
        self.reported_drops = drops
        self.relay.say(f"{self.name}: {drops} live messages dropped {when} ({self._counts()}): it was "
                       f"more than {self.relay.max_lag_s:g} s behind")
        self.push_urgent(_status(1, f"turtle-cosim: {drops} live messages dropped {when} because this "
                                    f"connection was more than {self.relay.max_lag_s:g} s behind "
                                    f"({self._counts()}); the .mcap log has them all",
                                 "turtle-cosim-drops"))

    def sent(self, now: float, n_data: int) -> None:
        """After a batch was handed to the socket: a stall that is over is reported."""
        if self.stalled_since is None:
            return
        self.late += n_data
        if self.lag(now) <= CAUGHT_UP_S and self.queued_bytes < HIGH_WATER:
            took = self.max_lag
            drops = sum(self.dropped.values())
            what = (f"caught up after falling {took:.1f} s behind the live run: {self.late} messages "
                    f"delivered late, {drops} dropped" + (f" ({self._counts()})" if drops else ""))
            self.relay.say(f"{self.name} {what}")
            self.push_urgent(_status(1 if drops else 0, f"turtle-cosim: {what}", "turtle-cosim-lag"))
            self.reported_drops = drops
            self.stalled_since, self.max_lag = None, 0.0

    def take(self, limit: int) -> tuple[list[bytes], int]:
        out, size, n_data = [], 0, 0
        while self.urgent and size < limit:
            frame = self.urgent.popleft()[1]
            out.append(frame)
            size += len(frame)
        while self.queue and size < limit:
            _, frame, sub = self.queue.popleft()
            self.queued_bytes -= len(frame)
            out.append(frame)
            size += len(frame)
            n_data += sub is not None
        return out, n_data


# ---------------------------------------------------------------------- the server
class LiveServer:
    """The relay on `port` (bound at construction) in front of the SDK's server (see the module
    docstring). `say` prints a line on the terminal (stderr)."""

    def __init__(self, port: int = 8765, host: str = "127.0.0.1", say: Callable[[str], None] | None = None):
        self.host = host
        self.sock = bind(host, port)
        self.port = self.sock.getsockname()[1]
        self.max_lag_s = _max_lag()
        self.say = say or (lambda text: print(f"cosim run: {text}", file=sys.stderr, flush=True))
        self.subscribed = threading.Event()
        self.clients: list[_Client] = []
        self._latest_subscribe = 0.0
        self._channels: dict[int, str] = {}   # channel id -> topic (from the SDK's advertise)
        self._latched: Callable[[str], list] = lambda topic: []
        self._sdk = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._count = 0
        self._stopping = False
        self._last_rx = 0.0   # when the SDK's server last sent the relay anything

    # ------------------------------------------------------------------ life cycle
    def start(self, context, latched: Callable[[str], list] | None = None, name: str = "turtle-cosim") -> None:
        """Start the SDK's server on `context` (127.0.0.1, a free port) and the relay in front of it.
        latched(topic) -> [(log_time, data), ...]: the messages a new subscriber of a latched topic
        gets first."""
        import foxglove as fg

        if latched is not None:
            self._latched = latched
        try:
            self._sdk = fg.start_server(name=name, host="127.0.0.1", port=0, context=context,
                                        message_backlog_size=SDK_BACKLOG)
        except (OSError, RuntimeError) as exc:
            raise CosimError(f"live: cannot start the WebSocket server: {exc}") from None
        self.sdk_port = self._sdk.port
        ready = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(ready,), name="cosim-live-relay", daemon=True)
        self._thread.start()
        ready.wait(10)

    def wait_for_subscriber(self, settle: float = 0.25, poll: float = 0.02) -> None:
        """Block until a client has subscribed to a channel, then until its subscriptions have settled
        (no new one for `settle` s, at most 1 s). Signals act at once (short waits)."""
        while not self.subscribed.wait(poll):
            pass
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end and time.monotonic() - self._latest_subscribe < settle:
            time.sleep(poll)

    def stop(self, flush_s: float = 0.25) -> None:
        """Stop the SDK's server (it closes the relay's connections after what it had queued), give
        each client's queue up to `flush_s` to drain, print the counts of what a client lost, stop the
        relay."""
        if self._stopping:
            return
        self._stopping = True
        # The SDK's server drops what it still has queued when it stops: first let it hand the relay
        # what the run logged last (its connections go quiet), for at most flush_s.
        t_end = time.monotonic() + flush_s
        while self.clients and time.monotonic() < t_end and time.monotonic() - self._last_rx < 0.03:
            time.sleep(0.005)
        if self._sdk is not None:
            try:
                self._sdk.stop()
            except Exception:  # noqa: BLE001 - stopping is best effort; the log is what matters
                pass
            self._sdk = None
        loop = self._loop
        if loop is not None and self._thread is not None and self._thread.is_alive():
            try:
                asyncio.run_coroutine_threadsafe(self._shutdown(flush_s), loop).result(flush_s + 1.0)
            except Exception:  # noqa: BLE001 - the loop is gone or slow: the process ends anyway
                pass
            loop.call_soon_threadsafe(loop.stop)
            self._thread.join(1.0)
        try:
            self.sock.close()
        except OSError:
            pass

    # ------------------------------------------------------------------ the relay's thread
    def _run(self, ready: threading.Event) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        asyncio.set_event_loop(loop)

        async def serve():
            self._server = await asyncio.start_server(self._accept, sock=self.sock, limit=1 << 16)

        loop.run_until_complete(serve())
        ready.set()
        try:
            loop.run_forever()
        finally:
            for task in asyncio.all_tasks(loop):
                task.cancel()
            try:
                loop.run_until_complete(asyncio.sleep(0))
            except Exception:  # noqa: BLE001
                pass
            loop.close()

    async def _shutdown(self, flush_s: float) -> None:
        self._server.close()
        t_end = time.monotonic() + flush_s
        while time.monotonic() < t_end and any(not c.closed for c in self.clients):
            await asyncio.sleep(0.005)
        for c in self.clients:
            if not c.closed:
                self._final_report(c)
                c.closed = True
                c.wake.set()
                try:
                    c.writer.write(_frame(0x8, struct.pack("!H", 1001) + b"run ended"))
                    c.writer.close()
                except Exception:  # noqa: BLE001
                    pass
        tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)

    def _final_report(self, c: _Client) -> None:
        drops = sum(c.dropped.values())
        if drops > c.reported_drops or (drops and c.stalled_since is not None):
            c._report_drops("in all")
        elif c.stalled_since is not None:
            self.say(f"{c.name} was still {c.lag(time.monotonic()):.1f} s behind when it ended; none dropped")

    def topic_of_sub(self, client: _Client, sub: int) -> str:
        return self._channels.get(client.subs.get(sub, -1), f"subscription {sub}")

    async def _accept(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        peer = "%s:%s" % writer.get_extra_info("peername")[:2]
        try:
            request = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), 10)
        except (asyncio.IncompleteReadError, asyncio.LimitOverrunError, asyncio.TimeoutError, OSError):
            writer.close()
            return
        lines = request.decode("latin-1").split("\r\n")
        offered = [p.strip() for line in lines[1:] if line.lower().startswith("sec-websocket-protocol:")
                   for p in line.split(":", 1)[1].split(",")]
        chosen = next((p for p in SUBPROTOCOLS if p in offered), None)
        if chosen is None:
            body = (f"turtle-cosim live view: offer the WebSocket subprotocol {SUBPROTOCOLS[1]} or "
                    f"{SUBPROTOCOLS[0]} (got {', '.join(offered) or 'none'})\n").encode()
            writer.write(b"HTTP/1.1 400 Bad Request\r\nContent-Type: text/plain\r\nConnection: close\r\n"
                         b"Content-Length: %d\r\n\r\n" % len(body) + body)
            await _close(writer)
            return
        kept = [line for line in lines[1:] if line and not line.lower().startswith(
            ("sec-websocket-protocol:", "sec-websocket-extensions:"))]
        upstream_request = "\r\n".join([lines[0], *kept, f"Sec-WebSocket-Protocol: {SDK_SUBPROTOCOL}", "", ""])
        try:
            up_reader, up_writer = await asyncio.open_connection("127.0.0.1", self.sdk_port, limit=1 << 16)
        except OSError:
            writer.write(b"HTTP/1.1 503 Service Unavailable\r\nConnection: close\r\nContent-Length: 0\r\n\r\n")
            await _close(writer)
            return
        up_writer.write(upstream_request.encode("latin-1"))
        try:
            response = await asyncio.wait_for(up_reader.readuntil(b"\r\n\r\n"), 10)
        except (asyncio.IncompleteReadError, asyncio.LimitOverrunError, asyncio.TimeoutError, OSError):
            writer.close()
            up_writer.close()
            return
        rlines = response.decode("latin-1").split("\r\n")
        if " 101 " not in rlines[0] + " ":
            writer.write(response)     # the SDK's own refusal, as it is
            await _close(writer)
            up_writer.close()
            return
        rlines = [line for line in rlines if not line.lower().startswith("sec-websocket-protocol:")]
        rlines.insert(1, f"Sec-WebSocket-Protocol: {chosen}")
        sock = writer.get_extra_info("socket")
        if sock is not None:   # a small kernel buffer: a client that stops reading is seen at once
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 128 * 1024)
            except OSError:
                pass
        writer.transport.set_write_buffer_limits(high=HIGH_WATER)
        writer.write("\r\n".join(rlines[:-2] + ["", ""]).encode("latin-1"))
        self._count += 1
        client = _Client(self, self._count, peer, chosen, writer)
        self.clients.append(client)
        self.say(f"{client.name} connected")
        tasks = [asyncio.ensure_future(self._downstream(client, up_reader)),
                 asyncio.ensure_future(self._upstream(client, reader, up_writer)),
                 asyncio.ensure_future(self._send(client))]
        try:
            await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
            if tasks[0].done():   # the SDK closed (the run ended): what is queued still goes out
                t_end = time.monotonic() + 0.25
                while (client.queue or client.urgent) and not tasks[2].done() and time.monotonic() < t_end:
                    await asyncio.sleep(0.005)
        except asyncio.CancelledError:
            pass
        finally:
            for t in tasks:
                t.cancel()
            if not client.closed:
                client.closed = True
                self._final_report(client)
                if not self._stopping:
                    self.say(f"{client.name} disconnected")
            if not tasks[0].done():   # the client left: a closing handshake for the SDK's server
                try:
                    up_writer.write(_client_close())
                    await asyncio.wait_for(up_writer.drain(), 0.1)
                except Exception:  # noqa: BLE001
                    pass
            for w in (writer, up_writer):
                try:
                    w.close()
                except Exception:  # noqa: BLE001
                    pass

    async def _downstream(self, client: _Client, up: asyncio.StreamReader) -> None:
        """SDK -> client: frames queued as they come (message data droppable, the rest never)."""
        buf = bytearray()
        while True:
            data = await up.read(1 << 16)
            if not data:
                return
            buf += data
            now = self._last_rx = time.monotonic()
            end = 0
            for at, fin, opcode, head, size in _split_frames(buf):
                end = at + size
                frame = bytes(buf[at:end])
                if opcode == 0x2 and fin and size > head and frame[head] == _OP_MESSAGE_DATA:
                    sub, log_time = struct.unpack_from("<IQ", frame, head + 1)
                    seen = client.latched.get(sub)
                    if seen is not None:   # a latched topic: not twice
                        key = (log_time, frame[head + 13:])
                        if key in seen:
                            continue
                        seen.add(key)
                    client.push(frame, sub, now)
                    continue
                if opcode == 0x1 and fin:
                    self._server_text(frame[head:])
                client.push(frame, None, now)
            if end:
                del buf[:end]

    def _server_text(self, payload: bytes) -> None:
        try:
            msg = json.loads(payload)
        except ValueError:
            return
        if isinstance(msg, dict) and msg.get("op") == "advertise":
            for ch in msg.get("channels", []):
                if isinstance(ch, dict) and "id" in ch and "topic" in ch:
                    self._channels[ch["id"]] = ch["topic"]

    async def _upstream(self, client: _Client, reader: asyncio.StreamReader, up: asyncio.StreamWriter) -> None:
        """client -> SDK: forwarded as they are; subscriptions are noted (latched topics, --wait)."""
        buf = bytearray()
        while True:
            data = await reader.read(1 << 16)
            if not data:
                return
            buf += data
            end = 0
            for at, fin, opcode, head, size in _split_frames(buf):
                end = at + size
                if opcode == 0x1 and fin and head >= 6:
                    mask = bytes(buf[at + head - 4:at + head])
                    self._client_text(client, _unmask(bytes(buf[at + head:at + size]), mask))
            if end:
                up.write(bytes(buf[:end]))
                del buf[:end]
                await up.drain()

    def _client_text(self, client: _Client, payload: bytes) -> None:
        try:
            msg = json.loads(payload)
        except ValueError:
            return
        if not isinstance(msg, dict):
            return
        if msg.get("op") == "subscribe":
            new = []
            for s in msg.get("subscriptions", []):
                if isinstance(s, dict) and isinstance(s.get("id"), int) and isinstance(s.get("channelId"), int):
                    client.subs[s["id"]] = s["channelId"]
                    if self._channels.get(s["channelId"]) in LATCHED_TOPICS:
                        client.latched[s["id"]] = set()
                        new.append(s["id"])
            if client.subs:
                self._latest_subscribe = time.monotonic()
                self.subscribed.set()
            for sub in new:   # now and once more when the SDK surely has the subscription
                self._replay(client, sub)
                asyncio.get_running_loop().call_later(0.3, self._replay, client, sub)
        elif msg.get("op") == "unsubscribe":
            for sid in msg.get("subscriptionIds", []):
                client.subs.pop(sid, None)
                client.latched.pop(sid, None)

    def _replay(self, client: _Client, sub: int) -> None:
        """The latched messages a subscriber has not had yet, as message data of its subscription."""
        seen = client.latched.get(sub)
        if seen is None or client.closed:
            return
        for log_time, data in sorted(self._latched(self.topic_of_sub(client, sub))):
            key = (log_time, bytes(data))
            if key in seen:
                continue
            seen.add(key)
            client.push_urgent(_frame(0x2, struct.pack("<BIQ", _OP_MESSAGE_DATA, sub, log_time) + key[1]))

    async def _send(self, client: _Client) -> None:
        """The client's writer: batches of queued frames, waiting while its socket is full."""
        w = client.writer
        while not client.closed:
            if not client.queue and not client.urgent:
                client.wake.clear()
                await client.wake.wait()
                continue
            frames, n_data = client.take(HIGH_WATER)
            w.write(b"".join(frames))
            await w.drain()
            client.sent(time.monotonic(), n_data)


async def _close(writer) -> None:
    try:
        await writer.drain()
        writer.close()
    except Exception:  # noqa: BLE001
        pass
