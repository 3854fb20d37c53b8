"""Serving security: saves confined to a workspace, remote access gated by a token.

The gate is tested with real connections: HTTP (urllib), a websocket client speaking viser's
subprotocol, and headless Chromium (the page a user opens)."""

from __future__ import annotations

import asyncio
import stat
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
import viser

from app.recovery import RecoveryStore
from app.server import create_app
from app.workspace import Workspace, WorkspaceError, default_workspace
from geometry.assembly import DEFAULT_AIRCRAFT

TIMEOUT = 60.0


@pytest.fixture
def plane(tmp_path) -> Path:
    ws = tmp_path / "ws"
    ws.mkdir()
    p = ws / "plane.toml"
    p.write_bytes(DEFAULT_AIRCRAFT.read_bytes())
    return p


@pytest.fixture
def app(plane, tmp_path):
    a = create_app(plane, recovery=RecoveryStore(tmp_path / "rec"), offer_recovery=False)
    yield a
    a.stop()


def _snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


# --------------------------------------------------------------------------- workspace


def test_workspace_defaults():
    assert default_workspace("/some/dir/plane.toml") == Path("/some/dir").resolve()
    # a new design and the bundled examples go to the user's data dir, never into assets/
    assert default_workspace(None).name == "stripsynth"
    assert default_workspace(DEFAULT_AIRCRAFT) == default_workspace(None)


@pytest.mark.parametrize(
    "name, why",
    [
        ("../x", "no folders"),
        ("..", "'..' is not a file name"),
        ("/tmp/evil.toml", "no folders"),
        ("sub/evil.toml", "no folders"),
        ("sub\\evil.toml", "no folders"),
        (".hidden.toml", "hidden"),
        ("pyproject.py", "end in .toml"),
        ("", "type a file name"),
    ],
)
def test_save_as_refuses_anything_but_a_plain_name(app, plane, tmp_path, name, why):
    before = _snapshot(tmp_path)
    app.panels.save_path.value = name
    msg = app.file_action("Save as")
    assert msg is not None and why in msg, msg
    assert why in app.panels.file_msg.content  # shown in the File panel
    assert _snapshot(tmp_path) == before  # nothing written anywhere
    assert app.session.path == plane


def test_save_as_refuses_a_symlink_leading_out(app, plane, tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    victim = outside / "config.toml"
    victim.write_text("keep = true\n")
    (plane.parent / "link.toml").symlink_to(victim)
    app.panels.save_path.value = "link.toml"
    msg = app.file_action("Save as")
    assert msg is not None and "leads out of the workspace" in msg
    assert victim.read_text() == "keep = true\n"
    assert (plane.parent / "link.toml").is_symlink()


def test_save_as_plain_name_saves_inside_the_workspace(app, plane):
    app.panels.save_path.value = "  second  "
    assert app.file_action("Save as") is None
    saved = plane.parent / "second.toml"
    assert saved.is_file() and saved.read_bytes().startswith(b"format = 1")
    assert app.session.path == saved and not app.session.dirty
    assert "saved" in app.panels.file_msg.content
    # "Save" now writes the new file (it is inside the workspace)
    app.session.set_flight("airspeed", 19.0)
    assert app.file_action("Save") is None
    assert "airspeed = 19.0" in saved.read_text()


def test_save_as_existing_file_needs_confirmation(app, plane):
    other = plane.parent / "other.toml"
    other.write_text("# someone else's design\n")
    app.panels.save_path.value = "other.toml"
    msg = app.file_action("Save as")
    assert msg is not None and "confirm to overwrite" in msg
    assert other.read_text() == "# someone else's design\n"
    assert app.file_action("Save as", overwrite=True) is None  # what the dialog's button does
    assert other.read_text().startswith("format = 1")
    # the file being edited is overwritten without asking
    app.panels.save_path.value = "other"
    assert app.file_action("Save as") is None


def test_save_of_a_file_outside_the_workspace_is_refused(plane, tmp_path):
    ws = tmp_path / "elsewhere"
    ws.mkdir()
    a = create_app(plane, recovery=False, offer_recovery=False, workspace=ws)
    try:
        before = plane.read_bytes()
        a.session.set_flight("airspeed", 19.0)
        msg = a.file_action("Save")
        assert msg is not None and "outside the workspace" in msg and "Save as" in msg
        assert plane.read_bytes() == before
        a.panels.save_path.value = "copy"
        assert a.file_action("Save as") is None and (ws / "copy.toml").is_file()
    finally:
        a.stop()


def test_workspace_option_must_be_a_directory(tmp_path):
    with pytest.raises(WorkspaceError, match="not an existing directory"):
        Workspace.for_file(None, tmp_path / "missing")


def test_recovery_file_is_private(tmp_path):
    store = RecoveryStore(tmp_path / "cache" / "stripsynth")
    p = store.write("format = 1\n", tmp_path / "plane.toml")
    assert stat.S_IMODE(p.stat().st_mode) == 0o600
    assert stat.S_IMODE(store.dir.stat().st_mode) == 0o700
    p.chmod(0o644)  # an older, readable one is tightened on the next autosave
    store.write("format = 1\n", tmp_path / "plane.toml")
    assert stat.S_IMODE(p.stat().st_mode) == 0o600


def test_recovery_dir_is_the_user_cache(monkeypatch, tmp_path):
    from app.recovery import default_dir

    monkeypatch.delenv("STRIPSYNTH_RECOVERY_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert default_dir() == tmp_path / "cache" / "stripsynth"


# --------------------------------------------------------------------------- token gate


def _status(url: str, headers: dict[str, str] | None = None) -> int:
    req = urllib.request.Request(url, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status
    except urllib.error.HTTPError as e:
        return e.code


def _ws(port: int, headers: dict[str, str]) -> str:
    """Open viser's websocket through ``port``: "ok <bytes>" on its first message, else the
    refusal."""
    from websockets.asyncio.client import connect
    from websockets.exceptions import InvalidStatus

    async def go() -> str:
        try:
            async with connect(
                f"ws://127.0.0.1:{port}/",
                additional_headers=headers,
                subprotocols=[f"viser-v{viser.__version__}"],
                max_size=None,
            ) as c:
                first = await asyncio.wait_for(c.recv(), 20)
                return f"ok {len(first)}"
        except InvalidStatus as e:
            return f"refused {e.response.status_code}"

    # a thread of its own: Playwright's sync API (the browser tests) keeps an event loop
    # running in the main thread, where asyncio.run refuses to start another
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(1) as ex:
        return ex.submit(asyncio.run, go()).result(60)


@pytest.fixture
def gated():
    a = create_app(recovery=False, offer_recovery=False, token="t0ken-for-tests")
    yield a
    a.stop()


def test_token_gate_refuses_http_and_websocket_without_the_token(gated):
    port = gated.port
    assert gated.url == f"http://127.0.0.1:{port}/?token=t0ken-for-tests"
    assert port != gated.server.get_port()  # viser itself sits behind, on loopback
    assert _status(f"http://127.0.0.1:{port}/") == 403
    assert _status(f"http://127.0.0.1:{port}/?token=wrong") == 403
    assert _ws(port, {}).startswith("refused 403")
    assert _ws(port, {"Cookie": "stripsynth_token=wrong"}).startswith("refused 403")
    assert gated.gate.refused == 4
    assert not gated.server.get_clients()


def test_token_gate_serves_a_client_with_the_token(gated):
    port = gated.port
    with urllib.request.urlopen(gated.url, timeout=10) as r:
        assert r.status == 200 and b"<html" in r.read(2000).lower()
        cookie = r.headers["Set-Cookie"]
    assert "stripsynth_token=t0ken-for-tests" in cookie and "HttpOnly" in cookie
    assert _status(f"http://127.0.0.1:{port}/", {"Authorization": "Bearer t0ken-for-tests"}) == 200
    assert _ws(port, {"Cookie": "stripsynth_token=t0ken-for-tests"}).startswith("ok ")


def test_token_gate_in_the_browser(gated):
    """Chromium with the printed link gets the configurator (its websocket carries the cookie);
    a page without the token gets the refusal text and no client connects."""
    from app.screenshot import Browser

    with Browser() as b:
        with b.view(gated.server, (800, 500), TIMEOUT, url=gated.url) as v:
            assert v.client is not None
            v.page.get_by_role("button", name="Add wing segment").wait_for(timeout=TIMEOUT * 1000)
        ctx = b._browser.new_context()
        try:
            page = ctx.new_page()
            page.goto(f"http://127.0.0.1:{gated.port}/")
            assert "needs its access token" in page.inner_text("body")
            known = set(gated.server.get_clients())
            time.sleep(1.0)
            assert set(gated.server.get_clients()) <= known
        finally:
            ctx.close()


def test_default_serving_is_loopback_without_a_gate(app):
    assert app.gate is None and app.token is None
    assert app.url == f"http://127.0.0.1:{app.port}/" and app.port == app.server.get_port()
    assert _status(app.url) == 200
    assert _ws(app.port, {}).startswith("ok ")


def test_non_loopback_needs_a_token():
    from app.gate import GateError
    from app.server import StripsynthApp
    from app.session import Session

    with pytest.raises(GateError, match="needs an access token"):
        StripsynthApp(Session(recovery=False, start=False), host="0.0.0.0")


def test_cli_refuses_a_remote_bind_without_a_working_gate(monkeypatch, capsys):
    """aiohttp missing: no gate, so ``--host 0.0.0.0`` is refused (exit 2) before anything
    listens."""
    from app import cli

    monkeypatch.setitem(sys.modules, "aiohttp", None)  # import aiohttp -> ImportError
    assert cli.main(["serve", "--host", "0.0.0.0", "--port", "0"]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.startswith("error: serving beyond this machine needs the access-token gate")
    assert len(err.strip().splitlines()) == 1


def test_cli_serve_help_names_the_options(capsys):
    from app import cli

    with pytest.raises(SystemExit):
        cli.main(["serve", "--help"])
    text = capsys.readouterr().out
    assert "--token" in text and "--workspace" in text


def test_save_as_in_the_browser_refuses_paths_and_confirms_overwrite(plane, tmp_path):
    """In Chromium: "../x" in "Save as name" is refused with the message in the File panel and
    nothing written; an existing file's name opens "Overwrite <name>?", and only its Overwrite
    button replaces the file."""
    import re

    from app.screenshot import Browser

    other = plane.parent / "other.toml"
    other.write_text("# someone else's design\n")
    a = create_app(plane, recovery=False, offer_recovery=False)
    try:
        assert a.wait_idle(TIMEOUT)
        with Browser() as b, b.view(a.server, (960, 700), TIMEOUT) as v:
            page = v.page
            page.get_by_text("File", exact=True).click()  # the folder starts collapsed
            row = page.locator(".mantine-Flex-root").filter(
                has=page.locator("label").filter(has_text=re.compile(r"^Save as name$"))
            )
            name = row.locator("input")
            before = _snapshot(tmp_path)
            name.fill("../x")
            name.press("Enter")
            _wait(lambda: a.panels.save_path.value == "../x")
            page.get_by_role("button", name="Save as", exact=True).click()
            page.locator("span").filter(has_text="no folders").first.wait_for()
            assert _snapshot(tmp_path) == before

            name.fill("other")
            name.press("Enter")
            _wait(lambda: a.panels.save_path.value == "other")
            page.get_by_role("button", name="Save as", exact=True).click()
            page.get_by_text("Overwrite other.toml?").wait_for()
            assert other.read_text() == "# someone else's design\n"
            page.get_by_role("button", name="Overwrite", exact=True).click()
            _wait(lambda: other.read_text().startswith("format = 1"))
            assert a.session.path == other
    finally:
        a.stop()


def _wait(pred, timeout: float = TIMEOUT) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if pred():
            return
        time.sleep(0.05)
    raise AssertionError("timed out")


def test_cli_refuses_a_missing_workspace(capsys, tmp_path):
    from app import cli

    assert cli.main(["serve", "--workspace", str(tmp_path / "nope"), "--port", "0"]) == 2
    out, err = capsys.readouterr()
    assert (
        out == ""
        and err.strip() == f"error: --workspace {tmp_path / 'nope'}: not an existing directory"
    )
