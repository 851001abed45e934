"""The operator console without a simulation: the message protocol, the pace, the hub's
bounded slots, and the real server (uvicorn) refusing requests without the token or from
another origin, and malformed messages."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
import urllib.error
import urllib.request

import pytest

pytest.importorskip("starlette")
websockets = pytest.importorskip("websockets")

from dcpp_sumo.console import protocol  # noqa: E402
from dcpp_sumo.console.hub import NOTICES, Hub  # noqa: E402
from dcpp_sumo.console.pacing import Pacer  # noqa: E402
from dcpp_sumo.console.server import ConsoleServer  # noqa: E402


def answer(**changes):
    msg = {"type": "answer", "request": 3, "action": "approve", "rank": 2, "shown_ms": 1000.0,
           "answered_ms": 3500.0}  # fmt: skip
    msg.update(changes)
    return json.dumps({k: v for k, v in msg.items() if v is not ...})


def test_protocol_accepts_an_answer_and_measures_the_decision():
    msg = protocol.parse_client(answer())
    assert msg == {"type": "answer", "request": 3, "action": "approve", "rank": 2,
                   "decision_ms": 2500.0}  # fmt: skip
    assert protocol.parse_client(answer(action="reject", rank=None))["rank"] is None
    assert protocol.parse_client(answer(action="replan", rank=...))["action"] == "replan"


@pytest.mark.parametrize(
    "text, why",
    [
        ("{not json", "not JSON"),
        ("[1, 2]", "JSON object"),
        (json.dumps({"type": "hello"}), "unknown message type"),
        (answer(extra=1), "unknown key"),
        (answer(request=0), "request"),
        (answer(request=True), "request"),
        (answer(action="drive"), "action"),
        (answer(rank=0), "rank"),
        (answer(rank="2"), "rank"),
        (answer(action="reject", rank=1), "only an approval"),
        (answer(shown_ms=float("nan")), "finite"),
        (answer(answered_ms=500.0), "not a decision time"),
        ("x" * 5000, "longer than"),
        (b"\x00\x01", "binary"),
    ],
)
def test_protocol_refuses_malformed_messages(text, why):
    with pytest.raises(protocol.ProtocolError, match=why):
        protocol.parse_client(text)


def test_pacer_holds_wall_clock_only_while_busy():
    wall = [0.0]
    waits = []

    def wait(seconds):
        waits.append(seconds)
        wall[0] += seconds

    pacer = Pacer(speed=2.0, fast_forward=True, wait=wait, clock=lambda: wall[0])
    for t in (1.0, 2.0, 3.0):  # idle: as fast as it goes
        pacer.pace(t, busy=False)
    assert waits == []
    pacer.pace(10.0, busy=True)  # the pace starts here
    pacer.pace(11.0, busy=True)
    pacer.pace(12.0, busy=True)
    assert wall[0] == pytest.approx(1.0)  # 2 simulated seconds at speed 2
    wall[0] += 5.0  # a slow step (planning): no race to catch up afterwards
    pacer.pace(12.1, busy=True)
    before = wall[0]
    pacer.pace(12.3, busy=True)
    assert wall[0] - before == pytest.approx(0.1)
    steady = Pacer(speed=1.0, fast_forward=False, wait=wait, clock=lambda: wall[0])
    steady.pace(0.0, busy=False)
    start = wall[0]
    steady.pace(0.5, busy=False)
    assert wall[0] - start == pytest.approx(0.5)


def test_hub_slots_coalesce_when_a_page_stops_reading():
    hub = Hub(("a", "b"))
    loop = asyncio.new_event_loop()
    try:
        box = hub.connect("a", loop)
        for i in range(1000):
            hub.register([[i, f"v{i}", 45, 18, 0]])
            hub.frame(f"frame {i}")
            hub.state("a", f"state {i}")
            hub.notice(f"notice {i}")
        hub.state("b", "not for a")
        sent = hub.take(box)
        assert sent[-2:] == ["state 999", "frame 999"]  # only the newest of each
        notices = [t for t in sent if t.startswith("notice")]
        assert len(notices) == NOTICES and notices[-1] == "notice 999"
        assert "not for a" not in sent
        numbered = [json.loads(t) for t in sent if t.startswith('{"type":"vehicles"')]
        assert [n for m in numbered for n, *_ in m["items"]] == list(range(1000))  # none lost
        again = hub.connect("a", loop)  # a reload takes the seat over
        assert box.closed and not again.closed
        assert "state 999" in hub.take(again)  # the seat's state at once
    finally:
        loop.close()


@pytest.fixture()
def server():
    hub = Hub(("alice",))
    hub.greeting = [protocol.encode("hello", protocol=1)]
    srv = ConsoleServer(hub, token="secret-token").start()
    yield hub, srv
    srv.stop()


def status(url: str, headers: dict | None = None) -> int:
    try:
        with urllib.request.urlopen(urllib.request.Request(url, headers=headers or {})) as r:
            return r.status
    except urllib.error.HTTPError as exc:
        return exc.code


def test_every_request_needs_the_token(server):
    _, srv = server
    base = f"http://127.0.0.1:{srv.port}"
    assert status(f"{base}/") == 403
    assert status(f"{base}/static/console.js") == 403
    assert status(f"{base}/?token=wrong") == 403
    assert status(f"{base}/?token=secret-token") == 200
    assert status(f"{base}/static/console.js?token=secret-token") == 200
    assert status(srv.url, {"Origin": "http://evil.example"}) == 403


async def _ws(url: str, origin: str | None = None):
    headers = {"Origin": origin} if origin else None
    return await websockets.connect(url, additional_headers=headers, open_timeout=5)


def test_websocket_needs_the_token_and_the_page_origin(server):
    _, srv = server
    base = f"ws://127.0.0.1:{srv.port}/ws"

    async def attempt(url, origin=None):
        try:
            ws = await _ws(url, origin)
        except websockets.exceptions.InvalidStatus as exc:
            return exc.response.status_code
        await ws.close()
        return 101

    own = f"http://127.0.0.1:{srv.port}"
    assert asyncio.run(attempt(base)) == 403
    assert asyncio.run(attempt(f"{base}?token=nope", own)) == 403
    assert asyncio.run(attempt(f"{base}?token=secret-token", "http://evil.example")) == 403
    assert asyncio.run(attempt(f"{base}?token=secret-token&seat=mallory", own)) == 403
    assert asyncio.run(attempt(f"{base}?token=secret-token", own)) == 101


def test_malformed_messages_are_refused_on_the_page_and_answers_reach_the_inbox(server):
    hub, srv = server
    url = f"ws://127.0.0.1:{srv.port}/ws?token=secret-token&seat=alice"

    async def talk():
        ws = await _ws(url, f"http://127.0.0.1:{srv.port}")
        got = [json.loads(await ws.recv()) for _ in range(1)]  # hello
        await ws.send("{broken")
        refused = json.loads(await ws.recv())
        await ws.send(answer())
        await ws.close()
        return got, refused

    got, refused = asyncio.run(talk())
    assert [m["type"] for m in got] == ["hello"]
    assert refused["type"] == "refused" and "not JSON" in refused["reason"]
    item = hub.wait(5.0)
    assert item is not None and item.seat == "alice" and item.message["rank"] == 2


def test_the_core_imports_nothing_of_the_console():
    code = (
        "import sys; import dcpp_sumo.cli, dcpp_sumo.run.runner, dcpp_sumo.sweep.execute, "
        "dcpp_sumo.report.document; "
        "bad = [m for m in sys.modules if m.split('.')[0] in "
        "('starlette', 'uvicorn', 'websockets') or m.startswith('dcpp_sumo.console')]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
