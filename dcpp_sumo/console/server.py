"""The console's web server: a Starlette app served by uvicorn in a thread of its own
(:class:`ConsoleServer`).

It serves the page (``static/``, hand-written: no build step, nothing from the internet) and
one WebSocket per page. Every HTTP and WebSocket request needs the run's token (``?token=``;
403 otherwise), and a request whose ``Origin`` is not the page's own is refused (403), so that
no other site open in the same browser can drive the console. The server never touches
libsumo: it moves messages between the pages and the :class:`~.hub.Hub`.
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import json
import logging
import secrets
import socket
import threading
import time
from importlib import resources
from urllib.parse import parse_qs

import uvicorn
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import HTMLResponse, PlainTextResponse, Response
from starlette.routing import Route, WebSocketRoute
from starlette.websockets import WebSocket, WebSocketDisconnect

from dcpp_sumo.console import protocol
from dcpp_sumo.console.hub import Hub, Inbound, Mailbox

log = logging.getLogger(__name__)

STATIC_FILES = {
    "console.js": "text/javascript; charset=utf-8",
    "console.css": "text/css; charset=utf-8",
    "favicon.svg": "image/svg+xml",
}
"""The page's files besides ``index.html`` (served from the package's ``static`` folder)."""
WS_MAX_BYTES = 65536
"""Messages longer than this close the connection (uvicorn); those over
:data:`~.protocol.MAX_MESSAGE_BYTES` are refused with a message."""


def _static(name: str) -> bytes:
    return resources.files("dcpp_sumo.console").joinpath("static", name).read_bytes()


class TokenGate:
    """ASGI middleware: the token in the query string, and an ``Origin`` (when the browser
    sends one) equal to the page's own (``http://`` + the request's ``Host``)."""

    def __init__(self, app, token: str) -> None:
        self.app, self.token = app, token

    def allowed(self, scope) -> bool:
        query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
        given = (query.get("token") or [""])[0]
        if not hmac.compare_digest(given.encode(), self.token.encode()):
            return False
        headers = dict(scope.get("headers") or [])
        origin = headers.get(b"origin")
        if origin is None:
            return True
        return origin.decode("latin-1") == "http://" + headers.get(b"host", b"").decode("latin-1")

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] not in ("http", "websocket") or self.allowed(scope):
            await self.app(scope, receive, send)
        elif scope["type"] == "http":
            refusal = PlainTextResponse("403: this console needs its token (see the terminal "
                                        "that started it)", status_code=403)  # fmt: skip
            await refusal(scope, receive, send)
        else:  # closing before accepting: uvicorn answers the handshake with 403
            await receive()
            await send({"type": "websocket.close", "code": 1008})


def build_app(hub: Hub, token: str, page: dict | None = None) -> TokenGate:
    """The console's ASGI app; ``page``: what the page needs before it connects (the seats,
    the ego's id), with the token added."""
    config = json.dumps({**(page or {}), "token": token, "seats": list(hub.seats)})
    config = config.replace("</", "<\\/")  # never ends the script element it sits in

    async def index(request: Request) -> Response:
        html = _static("index.html").decode("utf-8")
        html = html.replace("{{TOKEN}}", token).replace("{{CONFIG}}", config)
        return HTMLResponse(html, headers={"Cache-Control": "no-store"})

    async def static(request: Request) -> Response:
        name = request.path_params["name"]
        if name not in STATIC_FILES:
            return PlainTextResponse("404: no such file", status_code=404)
        return Response(_static(name), media_type=STATIC_FILES[name],
                        headers={"Cache-Control": "no-store"})  # fmt: skip

    async def socket_endpoint(ws: WebSocket) -> None:
        seat = ws.query_params.get("seat") or hub.seats[0]
        if seat not in hub.seats:
            await ws.close(code=1008, reason=f"no seat {seat!r}")
            return
        await ws.accept()
        box = hub.connect(seat, asyncio.get_running_loop())
        sender = asyncio.create_task(_send(ws, hub, box))
        try:
            await _receive(ws, hub, box)
        finally:
            hub.disconnect(box)
            box.wake.set()
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await sender

    app = Starlette(routes=[
        Route("/", index),
        Route("/static/{name}", static),
        WebSocketRoute("/ws", socket_endpoint),
    ])  # fmt: skip
    return TokenGate(app, token)


async def _send(ws: WebSocket, hub: Hub, box: Mailbox) -> None:
    """Send what the mailbox holds whenever it is woken; a slow page only delays it (the
    slots coalesce meanwhile)."""
    while not box.closed:
        await box.wake.wait()
        box.wake.clear()
        for text in hub.take(box):
            await ws.send_text(text)
    with contextlib.suppress(Exception):
        await ws.close(code=1000, reason="the seat was taken over by another page")


async def _receive(ws: WebSocket, hub: Hub, box: Mailbox) -> None:
    """Validate each message; answers go to the simulation's inbox, the rest is refused."""
    while not box.closed:
        try:
            event = await ws.receive()
        except (WebSocketDisconnect, RuntimeError):
            return
        if event["type"] == "websocket.disconnect":
            return
        received = time.time()
        text = event.get("text")
        try:
            msg = protocol.parse_client(text if text is not None else event.get("bytes") or b"")
        except protocol.ProtocolError as exc:
            hub.notice(protocol.encode("refused", reason=str(exc)), box.number)
            continue
        if not hub.submit(Inbound(box.seat, box.number, msg, received)):
            busy = protocol.encode("refused", request=msg.get("request"),
                                   reason="the console is busy: answer again")  # fmt: skip
            hub.notice(busy, box.number)


class ConsoleServer:
    """uvicorn serving :func:`build_app` in a daemon thread on ``host:port`` (port 0: a free
    one); :attr:`url` is the page's address with the token."""

    def __init__(self, hub: Hub, host: str = "127.0.0.1", port: int = 0,
                 token: str | None = None, page: dict | None = None) -> None:  # fmt: skip
        self.hub = hub
        self.token = token or secrets.token_urlsafe(24)
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._socket = socket.socket(family, socket.SOCK_STREAM)
        self._socket.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._socket.bind((host, port))
        self.host, self.port = host, self._socket.getsockname()[1]
        config = uvicorn.Config(
            build_app(hub, self.token, page), log_level="warning", lifespan="off",
            ws="websockets-sansio",
            ws_max_size=WS_MAX_BYTES, ws_per_message_deflate=False, access_log=False,
            log_config=None,
        )  # fmt: skip
        self._server = uvicorn.Server(config)
        self._thread = threading.Thread(target=self._serve, name="console-server", daemon=True)

    @property
    def url(self) -> str:
        shown = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{shown}:{self.port}/?token={self.token}"

    def _serve(self) -> None:
        asyncio.run(self._server.serve(sockets=[self._socket]))

    def start(self) -> ConsoleServer:
        self._thread.start()
        deadline = time.monotonic() + 10.0
        while not self._server.started and self._thread.is_alive():
            if time.monotonic() > deadline:
                break
            time.sleep(0.01)
        return self

    def stop(self, timeout: float = 5.0) -> None:
        """Close the connections (after sending what is queued) and end the thread."""
        self._server.should_exit = True
        self._thread.join(timeout)
        with contextlib.suppress(OSError):
            self._socket.close()
