"""Cost of the access-token gate (``app.gate``): the same app served directly by viser and
through the aiohttp reverse proxy, measured in one run.

Times, per path, the page load (HTTP GET of viser's 0.8 MB ``index.html``, gzip as a browser
asks for it) and a websocket session: connect with viser's subprotocol until the first
message of the state replay arrives. Prints medians and the gated / direct ratios.

    python benchmarks/bench_gate.py [-n 30]
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import sys
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from app.gate import TokenGate  # noqa: E402
from app.server import create_app  # noqa: E402

TOKEN = "bench-token"


def page_ms(url: str, headers: dict[str, str]) -> float:
    req = urllib.request.Request(url, headers={"Accept-Encoding": "gzip", **headers})
    t0 = time.perf_counter()
    with urllib.request.urlopen(req, timeout=30) as r:
        r.read()
    return 1e3 * (time.perf_counter() - t0)


async def ws_ms(port: int, headers: dict[str, str]) -> float:
    import viser
    from websockets.asyncio.client import connect

    t0 = time.perf_counter()
    async with connect(
        f"ws://127.0.0.1:{port}/",
        additional_headers=headers,
        subprotocols=[f"viser-v{viser.__version__}"],
        max_size=None,
    ) as c:
        await asyncio.wait_for(c.recv(), 30)
        return 1e3 * (time.perf_counter() - t0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=30, help="repetitions per measurement")
    args = ap.parse_args(argv)

    app = create_app(ROOT / "assets/aircraft/5seg_vtail.toml", recovery=False, offer_recovery=False)
    app.wait_idle(300)
    direct = app.port
    gate = TokenGate(direct, TOKEN).start()  # in front of the same viser server
    auth = {"Cookie": f"stripsynth_token={TOKEN}"}
    try:
        paths = {"direct": (direct, {}), "gated": (gate.port, auth)}
        pages: dict[str, list[float]] = {k: [] for k in paths}
        sockets: dict[str, list[float]] = {k: [] for k in paths}
        for port, hdr in paths.values():
            page_ms(f"http://127.0.0.1:{port}/", hdr)  # warm up (viser gzips the page once)
            asyncio.run(ws_ms(port, hdr))
        for _ in range(args.n):  # interleaved, so load changes hit both paths alike
            for name, (port, hdr) in paths.items():
                pages[name].append(page_ms(f"http://127.0.0.1:{port}/", hdr))
                sockets[name].append(asyncio.run(ws_ms(port, hdr)))
        rows = [(k, statistics.median(pages[k]), statistics.median(sockets[k])) for k in paths]
        for name, p, w in rows:
            print(f"{name:7s} page load {p:7.2f} ms | websocket to first message {w:7.2f} ms")
        (_, p0, w0), (_, p1, w1) = rows
        ratios = f"page {p1 / p0:.2f}x, websocket {w1 / w0:.2f}x"
        print(f"gated / direct: {ratios}  (medians of {args.n})")
    finally:
        gate.stop()
        app.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
