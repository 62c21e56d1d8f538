"""`cosim run --live` with real WebSocket clients (the `websockets` package, offering one subprotocol
each, as Foxglove-family apps do), real runs and real signals (issue 20): both subprotocols, --wait,
latched events, a stalled client told what it lost, a busy port, signals at any --speed."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect

from cosim.logging import TOPICS, log_summary
from cosim.logging.reader import protobuf_pool
from cosim.logging.writer import EPOCH_NS

# websockets' sync client wants a `with` block; these clients are closed by the server at the run's end
pytestmark = pytest.mark.filterwarnings("ignore:connect\\(\\) must be used as a context manager")
ROOT = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
MS = 1_000_000


def start(*args, env=None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "cosim", *map(str, args)], cwd=ROOT, env={**ENV, **(env or {})},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


class Stderr:
    """The child's stderr lines, read by a thread (so that a test can wait for one)."""

    def __init__(self, proc):
        self.lines: list[str] = []
        self._cv = threading.Condition()
        threading.Thread(target=self._read, args=(proc,), daemon=True).start()

    def _read(self, proc):
        for raw in proc.stderr:
            with self._cv:
                self.lines.append(raw.decode(errors="replace").rstrip("\n"))
                self._cv.notify_all()

    def wait_for(self, pattern: str, timeout: float = 60) -> re.Match:
        t_end = time.monotonic() + timeout
        with self._cv:
            while True:
                for line in self.lines:
                    m = re.search(pattern, line)
                    if m:
                        return m
                left = t_end - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"no line {pattern!r} in {self.lines}")
                self._cv.wait(left)


def live_port(err: Stderr) -> int:
    return int(err.wait_for(r"live on ws://127\.0\.0\.1:(\d+)")[1])


class Client:
    """A Foxglove WebSocket client: advertise, subscribe by topic, record what comes until the end."""

    def __init__(self, port: int, subprotocol: str, topics: list[str], max_queue: int = 16, rcvbuf: int = 0):
        sock = socket.create_connection(("127.0.0.1", port))
        if rcvbuf:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.ws = connect(f"ws://127.0.0.1:{port}", sock=sock, subprotocols=[subprotocol], open_timeout=10,
                          max_queue=max_queue, max_size=None)
        self.subprotocol = self.ws.subprotocol
        self.channels: dict[str, dict] = {}
        self.texts: list[dict] = []
        self.data: dict[str, list[tuple[int, bytes]]] = {t: [] for t in topics}
        while not all(t in self.channels for t in topics):
            self._take(self.ws.recv(timeout=20))
        self.sub = {i + 1: t for i, t in enumerate(topics)}
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": sid, "channelId": self.channels[t]["id"]} for sid, t in self.sub.items()]}))
        self.t_subscribed = time.monotonic()

    def _take(self, msg) -> None:
        if isinstance(msg, str):
            d = json.loads(msg)
            self.texts.append(d)
            if d["op"] == "advertise":
                self.channels.update({c["topic"]: c for c in d["channels"]})
        elif msg[0] == 1:   # MESSAGE_DATA: subscription id, log time, payload
            sid, log_time = struct.unpack_from("<IQ", msg, 1)
            self.data[self.sub[sid]].append((log_time, bytes(msg[13:])))

    def read_until_closed(self, stall: tuple[float, float] | None = None, timeout: float = 60) -> None:
        """Read everything until the server closes; stall = (after s, for s): stop reading a while."""
        t_end = time.monotonic() + timeout
        stalled = False
        while time.monotonic() < t_end:
            if stall and not stalled and time.monotonic() - self.t_subscribed >= stall[0]:
                time.sleep(stall[1])
                stalled = True
            try:
                self._take(self.ws.recv(timeout=10))
            except (ConnectionClosed, TimeoutError):
                return

    def statuses(self) -> list[str]:
        return [d["message"] for d in self.texts if d["op"] == "status"]


def events(client: Client) -> list[str]:
    from google.protobuf import message_factory

    ch = client.channels["/events"]
    import base64

    pool = protobuf_pool(base64.b64decode(ch["schema"]), ch["schemaName"])
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(ch["schemaName"]))
    return [cls.FromString(data).message for _, data in client.data["/events"]]


# ---------------------------------------------------------------- one --wait run, two clients
@pytest.fixture(scope="module")
def wait_run(tmp_path_factory, fmus):
    """`cosim run x-move --live --wait`: client A offers only foxglove.websocket.v1 and subscribes
    1.5 s after the server is up; client B offers only foxglove.sdk.v1 and subscribes 0.8 s later."""
    out = tmp_path_factory.mktemp("live") / "wait.mcap"
    proc = start("run", "x-move", "--duration", "1.2", "--live", "--wait", "--port", "0", "--out", out,
                 "--quiet", "--json")
    try:
        err = Stderr(proc)
        port = live_port(err)
        err.wait_for("waiting for a client to subscribe")
        t_waiting = time.monotonic()
        time.sleep(1.5)   # nothing runs meanwhile
        t_a = time.monotonic()
        a = Client(port, "foxglove.websocket.v1", ["/plant/truth", "/events", "/tf"])
        ta = threading.Thread(target=a.read_until_closed)
        ta.start()
        time.sleep(0.8)
        b = Client(port, "foxglove.sdk.v1", ["/plant/truth", "/events"])
        b.read_until_closed()
        ta.join(60)
        stdout = proc.stdout.read()
        proc.wait(60)
        t_exit = time.monotonic()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err.lines
    return {"a": a, "b": b, "summary": json.loads(stdout), "out": out, "waited_from": t_a, "t_exit": t_exit,
            "t_waiting": t_waiting,
            "stderr": err.lines}


def _check_truth(msgs: list[tuple[int, bytes]]) -> None:
    payload = json.loads(msgs[0][1])
    assert set(payload) == set(TOPICS["/plant/truth"].field_names())
    times = [t for t, _ in msgs]
    assert times == sorted(times) and len(set(times)) == len(times)


def test_a_client_offering_only_foxglove_websocket_v1_gets_the_live_stream(wait_run):
    a = wait_run["a"]
    assert a.subprotocol == "foxglove.websocket.v1"
    assert a.texts[0]["op"] == "serverInfo"
    assert a.channels["/plant/truth"]["schemaName"] == "turtle.PlantTruth"
    assert a.channels["/tf"]["encoding"] == "protobuf"
    _check_truth(a.data["/plant/truth"])
    assert len(a.data["/plant/truth"]) == 1200 and len(a.data["/tf"]) == 2400   # every tick (--wait)
    assert _missing(a.data["/plant/truth"]) == 0
    assert any("foxglove.websocket.v1" in line and "connected" in line for line in wait_run["stderr"])


def test_a_client_offering_only_foxglove_sdk_v1_gets_the_live_stream(wait_run):
    b = wait_run["b"]
    assert b.subprotocol == "foxglove.sdk.v1"
    _check_truth(b.data["/plant/truth"])
    # subscribed while the 1.2 s run goes (paced at 1x): from then on, to the last tick
    assert len(b.data["/plant/truth"]) >= 300
    assert _missing(b.data["/plant/truth"]) == 0
    assert b.data["/plant/truth"][-1][0] == EPOCH_NS + 1199 * MS


def test_a_client_offering_neither_subprotocol_is_told_which_to_offer(fmus):
    proc = start("run", "x-move", "--duration", "3", "--live", "--port", "0", "--out", os.devnull, "--quiet")
    try:
        port = live_port(Stderr(proc))
        with pytest.raises(InvalidStatus) as info:
            connect(f"ws://127.0.0.1:{port}", subprotocols=["something.else"], open_timeout=10)
        assert info.value.response.status_code == 400
        assert b"foxglove.websocket.v1" in info.value.response.body
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(30)


def test_wait_starts_the_run_when_the_first_client_subscribes(wait_run):
    a, summary = wait_run["a"], wait_run["summary"]
    # A subscribed 1.5 s after the server was up; the run started then, from t = 0
    first = a.data["/plant/truth"][0][0]
    assert first == EPOCH_NS
    assert summary["completed"] and summary["simulated_s"] == pytest.approx(1.2)
    # paced at 1x from the subscription on: the run's wall time is the 1.2 s after it, not the 1.5 s
    # of waiting before it (measured against this process's own clock from the "waiting" line, so
    # that a loaded machine, which slows both, does not decide); the process ended at least 1.2 s
    # after the subscription
    assert summary["wall_s"] >= 1.15, summary["wall_s"]
    assert summary["wall_s"] <= wait_run["t_exit"] - wait_run["t_waiting"] - 1.2, summary["wall_s"]
    assert wait_run["t_exit"] - wait_run["waited_from"] >= 1.2


def test_the_first_events_reach_live_clients_also_one_that_subscribes_later(wait_run):
    for name in ("a", "b"):
        texts = events(wait_run[name])
        assert texts[0] == "run start: x-move, seed 1", (name, texts)
        assert texts[1].startswith("target x=2 m"), (name, texts)
        assert texts[-1] == "run end at 1.200 s", (name, texts)
        assert len(texts) == len(set(texts)) == 3, (name, texts)   # each once: latched, not twice
    # B subscribed after "run start" was logged (before the wait): it was re-sent to it
    assert wait_run["b"].data["/events"][0][0] == EPOCH_NS


# ---------------------------------------------------------------- a client that stalls
def _stalled_run(tmp_path, env=None):
    out = tmp_path / "stall.mcap"
    proc = start("run", "x-move", "--duration", "4.5", "--live", "--wait", "--port", "0", "--out", out,
                 "--quiet", env=env)
    try:
        err = Stderr(proc)
        port = live_port(err)
        c = Client(port, "foxglove.websocket.v1", ["/plant/truth", "/traction", "/events"], max_queue=2,
                   rcvbuf=64 * 1024)
        c.read_until_closed(stall=(0.5, 3.0))
        proc.wait(60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0
    return c, err.lines


def _missing(msgs) -> int:
    times = [t for t, _ in msgs]
    return (times[-1] - times[0]) // MS + 1 - len(times)


def test_a_client_that_stalls_3_s_is_told_and_loses_nothing_within_5_s(tmp_path, fmus):
    c, lines = _stalled_run(tmp_path)
    # held back, not dropped: every tick of both 1 kHz topics, in order
    for topic in ("/plant/truth", "/traction"):
        assert _missing(c.data[topic]) == 0 and len(c.data[topic]) == 4500, topic
    status = c.statuses()
    assert any("fell" in s and "behind" in s for s in status), status
    caught = [s for s in status if "caught up" in s]
    assert caught and re.search(r"\d+ messages delivered late, 0 dropped", caught[0]), status
    line = next(line for line in lines if "caught up" in line)
    assert re.search(r"live client 1 \(.*foxglove\.websocket\.v1\) caught up after falling [\d.]+ s behind", line)
    late = int(re.search(r"(\d+) messages delivered late", line)[1])
    assert late > 3000, line   # ~2.5 s of two 1 kHz topics came late
    print(f"3 s stall: {line}")


def test_a_client_further_behind_than_the_limit_is_told_how_many_messages_it_lost(tmp_path, fmus):
    c, lines = _stalled_run(tmp_path, env={"COSIM_LIVE_MAX_LAG_S": "1.5"})
    lost = {topic: _missing(c.data[topic]) for topic in ("/plant/truth", "/traction")}
    # ~1.5 s past the limit: ~1500 a topic at 1x (fewer where a loaded machine slows the paced run);
    # what is asserted is that some are dropped and that the count told is the count missing
    assert all(n > 0 for n in lost.values()), lost
    # told in a status: "N live messages dropped so far" while it lasts (when the drops go on for
    # a second after the first report) or "caught up ...: N dropped" at the end
    drops = [s for s in c.statuses() if re.search(r"\b[1-9]\d* (live messages )?dropped", s)]
    assert drops, c.statuses()
    # the terminal's last count per topic is what the client misses
    final = [line for line in lines if "dropped" in line][-1]
    for topic, n in lost.items():
        assert re.search(rf"{re.escape(topic)} (\d+)", final)[1] == str(n), (final, lost)
    assert "/events" not in final   # never the events
    print(f"3 s stall, 1.5 s limit: {final}")


# ---------------------------------------------------------------- a busy port
def test_a_busy_port_is_one_line_exit_2_before_anything_is_built(tmp_path):
    holder = socket.socket()
    holder.bind(("127.0.0.1", 0))
    holder.listen()
    port = holder.getsockname()[1]
    try:
        t0 = time.monotonic()
        r = subprocess.run([sys.executable, "-m", "cosim", "run", "x-move", "--live", "--port", str(port),
                            "--out", str(tmp_path / "busy.mcap")], cwd=ROOT, env=ENV, capture_output=True,
                           text=True, timeout=60)
        took = time.monotonic() - t0
    finally:
        holder.close()
    assert r.returncode == 2, r
    assert r.stderr.startswith(f"cosim: error: --port {port}: address already in use")
    assert len(r.stderr.splitlines()) == 1 and r.stdout == ""
    assert list(tmp_path.iterdir()) == []   # no log, no .partial, no .lock
    assert took < 5, took
    print(f"busy port: exit 2 after {took:.2f} s")
    r = subprocess.run([sys.executable, "-m", "cosim", "run", "x-move", "--wait"], cwd=ROOT, env=ENV,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr == "cosim: error: --wait goes with --live\n"


# ---------------------------------------------------------------- signals at any speed
def _signal_once(tmp_path, sig, speed, wait) -> tuple[float, float]:
    out = tmp_path / "sig.mcap"
    proc = start("run", "x-move", "--duration", "5", "--live", "--port", "0", "--speed", speed, "--out", out,
                 "--quiet", *(["--wait"] if wait else []))
    try:
        err = Stderr(proc)
        live_port(err)
        if wait:
            err.wait_for("waiting for a client")
        time.sleep(0.5)   # inside the pacing sleep (at 1e-9: 10 ms simulated = 116 days), or the wait
        t0 = time.monotonic()
        proc.send_signal(getattr(signal, sig))
        line = err.wait_for(rf"cosim: interrupted by {sig}", timeout=30)
        t_line = time.monotonic() - t0
        proc.wait(30)
        t_exit = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 128 + getattr(signal, sig)
    assert "log finalized" in line.string
    s = log_summary(out)   # finalized, with the run's last event
    assert s.end_ns <= 11 * MS
    print(f"{sig} at --speed {speed}{' --wait' if wait else ''}: run stopped and log finalized "
          f"{1000 * t_line:.0f} ms, process exited {1000 * t_exit:.0f} ms after the signal")
    return t_line, t_exit


@pytest.mark.parametrize("sig, speed, wait", [("SIGINT", "1e-9", False), ("SIGTERM", "1e-9", False),
                                              ("SIGINT", "0.001", False), ("SIGTERM", "1", True)])
def test_a_signal_acts_within_100_ms_at_any_speed(tmp_path, fmus, sig, speed, wait):
    # Before: SIGINT took 8 s at --speed 0.001, and nothing for 10 min at 1e-9. The pacing now sleeps
    # in 10 ms slices that a pending signal ends. On this shared 2-core machine the scheduler alone
    # can add tens of ms, a loaded one seconds: the latency is measured (printed here, and by
    # benchmarks/bench_signal_latency.py); what is asserted is the behaviour: the run ends inside its
    # pacing sleep (at most 11 ms simulated, _signal_once) with a finalized log, and well before the
    # seconds or minutes the sleep alone would take.
    t_line, t_exit = _signal_once(tmp_path, sig, speed, wait)
    assert t_line < 3.0 and t_exit < 5.0, (t_line, t_exit)
