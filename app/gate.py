"""The access-token gate in front of the configurator server.

viser 1.1.1 has no authentication and no hook for one: its HTTP handler (``process_request``)
and its websocket handler are closures inside ``viser.infra.WebsockServer``. So when a token is
asked for (any non-loopback bind, or ``--token``), viser listens on 127.0.0.1 only, on a free
port, and an aiohttp reverse proxy listens on the requested address: it forwards the page
(HTTP GET) and the websocket to viser, and refuses (HTTP 403, before any websocket upgrade) every
request that does not present the token.

A client presents the token as ``?token=...`` in the URL (the link ``stripsynth serve`` prints),
as the ``stripsynth_token`` cookie that the first accepted page load sets (viser's client drops
the query string from its websocket URL, so the browser's websocket carries the cookie), or as
``Authorization: Bearer ...``. Tokens are compared in constant time (:func:`hmac.compare_digest`).
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import ipaddress
import logging
import secrets
import threading
from typing import Any

from geometry.errors import StripsynthError

log = logging.getLogger(__name__)

COOKIE = "stripsynth_token"
#: viser's own websocket limit (``get_render`` images); the proxy passes frames up to this size.
MAX_MESSAGE = 50 * 1024 * 1024
#: Ports tried after a busy one (viser does the same with its own port).
PORT_TRIES = 100
REFUSED = (
    "stripsynth: this configurator needs its access token: open the link that "
    "'stripsynth serve' printed (it ends in ?token=...)\n"
)


class GateError(StripsynthError):
    """The gate cannot run (no aiohttp, address unusable): the server must not start."""


def is_loopback(host: str) -> bool:
    """``host`` only reaches this machine (127.0.0.0/8, ::1, ``localhost``)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def new_token() -> str:
    """A fresh random access token (128 bits, URL-safe)."""
    return secrets.token_urlsafe(16)


def require_aiohttp() -> Any:
    """aiohttp, or a GateError that says why remote access is refused without it."""
    try:
        import aiohttp  # noqa: F401
        from aiohttp import web
    except ImportError as e:
        raise GateError(
            f"serving beyond this machine needs the access-token gate, which needs aiohttp "
            f"({e}); install it (pip install aiohttp) or serve on 127.0.0.1"
        ) from None
    return web


class TokenGate:
    """An aiohttp reverse proxy on ``host:port`` in front of viser on ``127.0.0.1:upstream``.

    ``start()`` binds (port 0: a free one; a busy port: the next free one, like viser) and
    returns once it listens; ``port`` is then the bound port. ``stop()`` closes the open
    websockets and joins the thread."""

    def __init__(self, upstream_port: int, token: str, host: str = "127.0.0.1", port: int = 0):
        self.web = require_aiohttp()
        if not token:
            raise GateError("the access token must not be empty")
        self.upstream = f"127.0.0.1:{upstream_port}"
        self.token = token
        self.host, self.port = host, port
        self.refused = 0  # requests refused (tests, the serve log)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._runner: Any = None
        self._session: Any = None
        self._sockets: set[Any] = set()
        self._error: BaseException | None = None

    # ------------------------------------------------------------------ token
    def authorized(self, request: Any) -> tuple[bool, bool]:
        """(accepted, came in the query string) for an aiohttp request."""

        def ok(v: str | None) -> bool:
            return bool(v) and hmac.compare_digest(v.encode(), self.token.encode())

        if ok(request.query.get("token")):
            return True, True
        auth = request.headers.get("Authorization", "")
        if auth.startswith("Bearer ") and ok(auth[7:].strip()):
            return True, False
        return ok(request.cookies.get(COOKIE)), False

    # ------------------------------------------------------------------ handlers
    async def _handle(self, request: Any) -> Any:
        web = self.web
        accepted, in_query = self.authorized(request)
        if not accepted:
            self.refused += 1
            log.warning(
                "refused %s %s from %s (no valid token)",
                request.method,
                request.path,
                request.remote,
            )
            return web.Response(status=403, text=REFUSED)
        if request.headers.get("Upgrade", "").lower() == "websocket":
            return await self._websocket(request)
        if request.method not in ("GET", "HEAD"):
            return web.Response(status=405, text="stripsynth: only GET is served\n")
        query = [(k, v) for k, v in request.query.items() if k != "token"]
        headers = {k: v for k, v in request.headers.items() if k.lower() == "accept-encoding"}
        async with self._session.request(
            request.method, f"http://{self.upstream}{request.path}", params=query, headers=headers
        ) as up:
            body = await up.read()
            keep = ("Content-Type", "Content-Encoding")
            resp = web.Response(
                status=up.status,
                body=body,
                headers={k: up.headers[k] for k in keep if k in up.headers},
            )
        if in_query:  # the page's own websocket cannot carry the query: give it a cookie
            resp.set_cookie(COOKIE, self.token, httponly=True, samesite="Strict", path="/")
        return resp

    async def _websocket(self, request: Any) -> Any:
        import aiohttp

        web = self.web
        asked = [p.strip() for p in request.headers.get("Sec-WebSocket-Protocol", "").split(",")]
        asked = [p for p in asked if p]
        try:
            up = await self._session.ws_connect(
                f"ws://{self.upstream}{request.path}",
                protocols=asked,
                max_msg_size=MAX_MESSAGE,
                autoclose=False,
            )
        except aiohttp.ClientError as e:
            return web.Response(status=502, text=f"stripsynth: configurator not reachable: {e}\n")
        # no permessage-deflate: viser turns it off too (too slow for its large messages)
        down = web.WebSocketResponse(
            protocols=(up.protocol,) if up.protocol else (),
            max_msg_size=MAX_MESSAGE,
            autoclose=False,
            compress=False,
        )
        await down.prepare(request)
        self._sockets.add(down)

        async def pump(src: Any, dst: Any) -> None:
            async for msg in src:
                if msg.type == aiohttp.WSMsgType.BINARY:
                    await dst.send_bytes(msg.data)
                elif msg.type == aiohttp.WSMsgType.TEXT:
                    await dst.send_str(msg.data)
                else:  # close / error: end this direction
                    break
            await dst.close(code=src.close_code or 1000)

        try:
            tasks = [asyncio.ensure_future(pump(up, down)), asyncio.ensure_future(pump(down, up))]
            _done, pending = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
            for t in pending:
                t.cancel()
            await asyncio.gather(*pending, return_exceptions=True)
        finally:
            self._sockets.discard(down)
            await up.close()
            await down.close()
        return down

    # ------------------------------------------------------------------ lifecycle
    async def _serve(self, ready: threading.Event) -> None:
        import aiohttp

        web = self.web
        app = web.Application()
        app.router.add_route("*", "/{tail:.*}", self._handle)
        self._session = aiohttp.ClientSession(auto_decompress=False)
        self._runner = web.AppRunner(app, access_log=None, shutdown_timeout=2.0)
        await self._runner.setup()
        port = self.port
        for attempt in range(PORT_TRIES):
            try:
                site = web.TCPSite(self._runner, self.host, port)
                await site.start()
                break
            except OSError as e:
                if port == 0 or attempt == PORT_TRIES - 1:
                    raise GateError(f"cannot listen on {self.host}:{port}: {e.strerror}") from None
                port += 1
        self.port = int(self._runner.addresses[0][1])
        ready.set()

    def start(self) -> TokenGate:
        ready = threading.Event()
        self._loop = asyncio.new_event_loop()

        def run() -> None:
            asyncio.set_event_loop(self._loop)
            try:
                self._loop.run_until_complete(self._serve(ready))
            except BaseException as e:
                self._error = e
                ready.set()
                return
            self._loop.run_forever()

        self._thread = threading.Thread(target=run, name="stripsynth-gate", daemon=True)
        self._thread.start()
        ready.wait(30.0)
        if self._error is not None:
            self._thread.join(5.0)
            err = self._error
            raise err if isinstance(err, GateError) else GateError(f"gate failed: {err}")
        return self

    async def _shutdown(self) -> None:
        for ws in list(self._sockets):
            with contextlib.suppress(Exception):
                await ws.close(code=1001, message=b"server stopping")
        if self._runner is not None:
            await self._runner.cleanup()
        if self._session is not None:
            await self._session.close()
        # what is still pending (a send to a client that went away) ends here, not at close
        rest = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        for t in rest:
            t.cancel()
        await asyncio.gather(*rest, return_exceptions=True)

    def stop(self) -> None:
        loop, thread = self._loop, self._thread
        if loop is None or thread is None or not thread.is_alive():
            return
        fut = asyncio.run_coroutine_threadsafe(self._shutdown(), loop)
        with contextlib.suppress(Exception):
            fut.result(10.0)
        loop.call_soon_threadsafe(loop.stop)
        thread.join(10.0)
        loop.close()
