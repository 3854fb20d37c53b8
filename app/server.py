"""The browser configurator: a viser server over one :class:`~app.session.Session`.

``serve()`` blocks (the ``stripsynth serve`` command); ``create_app()`` returns a running
:class:`StripsynthApp` (tests, screenshots). The scene and the GUI are server-level, so every
browser tab shows the same assembly and edits from any tab reach all of them; only modals
(recovery), notifications and downloads are per tab.

Threads: viser calls our ``def`` callbacks on its thread pool; they only call session methods
(short, locked edits) and small GUI updates. The session's worker thread computes and then calls
:meth:`StripsynthApp._on_session`, which renders scene + panels inside one ``server.atomic()``
block: the meshes first ("geometry"), then strips, derivatives and modes with the Gains tab
"updating…" ("aero"), then the gains from the session's synthesis thread ("result"). Scene drags
are ``async`` callbacks (ordered on the event loop) that only move nodes; the drop itself runs
on a pool thread.
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import logging
import os
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np
import viser

from app.gate import GateError, TokenGate, is_loopback, require_aiohttp
from app.panels import Panels, status_text
from app.pipeline import COMPILING
from app.recovery import Recovery, RecoveryStore
from app.scene import SceneView, aircraft_meshes, world_to_body
from app.session import Session, SessionState
from app.workspace import Workspace, WorkspaceError
from geometry.errors import AssemblyError, StripsynthError

log = logging.getLogger(__name__)

#: Width [px] of the control panel plus its margin ("large" controls): views are framed in the
#: part of the canvas left of it.
PANEL_PX = 400.0
#: The page the starting camera is framed for, before a tab reports its size: a small one, so
#: on larger pages the aircraft still lies beside the panel (a little smaller); the camera
#: buttons and reframing after an add use each tab's own size.
DEFAULT_PAGE = (960, 600)
#: Lateral CG offset [m] above which the aircraft is called asymmetric.
ASYMMETRY_TOL = 1e-3


class StripsynthApp:
    """A running configurator: ``server`` (ViserServer), ``session``, ``port``, ``url``.

    ``token``: clients must present it (see :mod:`app.gate`); required for a non-loopback
    ``host``. ``workspace``: the only directory "Save" / "Save as" write into (default: see
    :func:`app.workspace.default_workspace`)."""

    def __init__(self, session: Session, host: str = "127.0.0.1", port: int = 0,
                 verbose: bool = False, *, token: str | None = None,
                 workspace: Workspace | None = None):  # fmt: skip
        if not is_loopback(host) and not token:
            raise GateError(f"serving on {host} (beyond this machine) needs an access token")
        if token:
            require_aiohttp()  # before anything listens
        self.session = session
        self._ui = threading.RLock()  # every GUI / scene mutation from our threads
        self._start(session, host, port, verbose, token, workspace)
        self._unsubscribe = session.subscribe(self._on_session)
        self._frame_initial()
        # not earlier: started beside the GUI build, the first analysis' imports (seconds of
        # GIL-bound work) delayed the server's start by 1-3 s and showed the analysis no sooner
        session.start()

    def _start(self, session: Session, host: str, port: int, verbose: bool, token: str | None,
               workspace: Workspace | None) -> None:  # fmt: skip
        from geometry.catalog import load_catalog

        self.workspace = workspace or Workspace.for_file(session.path)
        self.token = token or None
        self.gate: TokenGate | None = None
        # behind the gate viser listens on loopback only, on a free port
        vhost, vport = ("127.0.0.1", 0) if token else (host, port)
        with contextlib.redirect_stdout(io.StringIO()):  # viser prints a banner regardless
            self.server = viser.ViserServer(host=vhost, port=vport, verbose=verbose)
        self.host = host
        self.port = self.server.get_port()
        if token:
            try:
                self.gate = TokenGate(self.port, token, host=host, port=port).start()
            except BaseException:
                with contextlib.redirect_stdout(io.StringIO()):
                    self.server.stop()
                raise
            self.port = self.gate.port
        shown = "127.0.0.1" if host in ("0.0.0.0", "::", "") else host
        shown = f"[{shown}]" if ":" in shown else shown
        self.url = f"http://{shown}:{self.port}/" + (f"?token={token}" if token else "")
        self._drag: dict[str, dict[str, Any]] = {}
        self._avl: dict[int, Any] = {}  # id(result.assembly) -> (assembly, comparison)
        self._avl_busy = False
        self._pending_recovery: Recovery | None = None
        self._modals: dict[int, Any] = {}
        self.last_download: tuple[str, bytes] | None = None  # for tests without a browser
        self.last_message: str = ""
        self.pushes = 0  # full renders done (benchmark / tests)
        self.geometry_pushed: tuple[int, float] = (-1, 0.0)  # (version, perf_counter) phase 1
        self.aero_pushed: tuple[int, float] = (-1, 0.0)  # phase 2: aero shown, gains updating
        self._drawn_aero: tuple[int, bool] = (0, False)  # (id, stale) of the strips drawn
        self._drawn_aero_ref: Any = None  # keeps that result alive (its id stays unique)
        with self._ui:
            self.scene = SceneView(self.server, on_click=self._on_click, on_drag=self._on_drag)
            self.panels = Panels(self.server, self, tuple(load_catalog()))
        self.server.on_client_connect(self._on_connect)

    # ------------------------------------------------------------------ lifecycle
    def wait_idle(self, timeout: float = 30.0) -> bool:
        """True once the worker is idle and the newest state has been pushed."""
        ok = self.session.wait_idle(timeout)
        with self._ui:
            self.server.flush()
        return ok

    def stop(self) -> None:
        """Stop the worker (joined), the server (threads joined); remove a clean recovery."""
        self._unsubscribe()
        self.session.close()
        if self.gate is not None:
            self.gate.stop()
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()

    # ------------------------------------------------------------------ rendering
    def _on_session(self, event: str, state: SessionState) -> None:
        if event in ("result", "aero"):  # "aero": derivatives and modes, gains updating
            self._render(state)
        elif event == "geometry":
            self._render_geometry(state)
        elif event == "progress":  # a long stage started (worker thread): the status only
            with self._ui:
                self.panels.status.content = status_text(state)
            if state.stage == COMPILING:  # the first run's minute: say it where it was started
                print(f"stripsynth: {COMPILING} ...", file=sys.stderr, flush=True)
        else:  # edit / selection / file: quick feedback before the analysis arrives
            with self._ui, self.server.atomic():
                self.scene.set_selection(state.selection)
                self.panels.render_file_state(state)
                self.panels.show_properties(state)
            if event == "file":  # another aircraft: frame it
                self._frame_initial()
                self.frame("iso")

    def _render(self, state: SessionState) -> None:
        t0 = time.perf_counter()
        r, valid = state.result, state.valid
        aircraft = (r.aircraft if r is not None else None) or (valid.aircraft if valid else None)
        meshes = aircraft_meshes(aircraft) if aircraft is not None else {}
        with self._ui, self.server.atomic():
            self.scene.set_selection(state.selection)
            self.scene.set_modules(meshes)
            aero = state.shown_aero
            drawn = (id(aero), bool(state.stale))
            if drawn != self._drawn_aero or aero is None:  # the gains' push redraws no strips
                self.scene.set_analysis(aero, state.stale)
                self._drawn_aero, self._drawn_aero_ref = drawn, aero
            # panels show the newest assembly (the user may have typed on meanwhile)
            self.panels.render(self.session.state())
            self.pushes += 1
            if state.synth_pending:
                self.aero_pushed = (state.computed_version, time.perf_counter())
        log.debug("render %.1f ms", 1000 * (time.perf_counter() - t0))

    def _render_geometry(self, state: SessionState) -> None:
        """Phase 1 of a push: the edited aircraft's meshes, before its analysis is done."""
        from geometry.layout import build_aircraft

        try:
            meshes = aircraft_meshes(build_aircraft(state.assembly))
        except StripsynthError:
            return
        with self._ui, self.server.atomic():
            self.scene.set_selection(state.selection)
            self.scene.set_modules(meshes)
            self.panels.status.content = status_text(state)
        self.geometry_pushed = (state.version, time.perf_counter())

    def _rerender(self) -> None:
        self._render(self.session.state())

    # ------------------------------------------------------------------ messages
    def _say(self, msg: str, client: Any = None, error: bool = True, where: Any = None) -> None:
        self.last_message = msg
        if where is not None:
            color = "#c00" if error else "#070"
            where.content = f"<span style='color:{color}'>{'⚠ ' if error else ''}{msg}</span>"
        if client is not None:
            try:
                client.add_notification("stripsynth", msg, color="red" if error else "green",
                                        auto_close_seconds=6.0)  # fmt: skip
            except Exception:
                pass

    def _guard(self, fn, client: Any = None, where: Any = None) -> str | None:
        """Run a session call; a user error becomes a message (returned), never a crash."""
        if where is not None:  # an old message goes; fn may leave a new one (e.g. "saved ...")
            where.content = ""
        try:
            fn()
            return None
        except StripsynthError as e:
            self._say(str(e), client, where=where)
            return str(e)
        except Exception as e:  # a bug: keep serving, say what happened
            log.error("%s", traceback.format_exc())
            msg = f"internal error: {type(e).__name__}: {e}"
            self._say(msg, client, where=where)
            return msg

    # ------------------------------------------------------------------ camera
    def _pose(self, view: str, size: tuple[int, int]):
        from app.screenshot import aircraft_points, frame_beside_panel

        try:
            pts = aircraft_points(self.session.aircraft())
        except StripsynthError:
            return None
        return frame_beside_panel(view, pts, size, min(PANEL_PX, 0.5 * size[0]))

    def _frame_initial(self) -> None:
        """The camera new tabs start with (and "Reset View" returns to): the aircraft framed
        in iso view, beside the panel, for a :data:`DEFAULT_PAGE` window."""
        pose = self._pose("iso", DEFAULT_PAGE)
        if pose is None:
            return
        cam = self.server.initial_camera
        cam.fov, cam.up = pose.fov, pose.up
        cam.position, cam.look_at = pose.position, pose.look_at

    def frame(self, view: str = "iso", client: Any = None) -> None:
        """Point the camera of ``client`` (default: every tab) at the whole aircraft from the
        ``view`` preset (iso, top, side, front), beside the panel."""
        clients = [client] if client is not None else list(self.server.get_clients().values())
        for c in clients:
            cam = c.camera
            w, h = int(cam.image_width or 0), int(cam.image_height or 0)
            pose = self._pose(view, (w, h) if w > 0 and h > 0 else DEFAULT_PAGE)
            if pose is None:
                return
            with self._ui, c.atomic():
                cam.fov = pose.fov
                cam.up_direction = pose.up
                cam.position = pose.position
                cam.look_at = pose.look_at

    # ------------------------------------------------------------------ palette / edits
    def add(self, type_name: str, client: Any = None) -> str | None:
        """A palette button: add the module (with its mirrored partner when mirrored editing
        is on), say what was added or that the aircraft is now asymmetric, frame it."""
        where = self.panels.palette_msg
        err = self._guard(lambda: self.session.add_module(type_name), client, where)
        if err is not None:
            return err
        added = self.session.last_added
        y = self.session.asymmetry()
        if abs(y) > ASYMMETRY_TOL:
            how = ("tick 'Edit mirrored pairs together' to add mirrored pairs, or "
                   if not self.session.mirror_edits else "")  # fmt: skip
            self._say(f"added {added[0]}: the aircraft is now asymmetric (CG y = {y:+.3f} m, "
                      f"it rolls at trim); {how}use Mirror to add its partner", client,
                      where=where)  # fmt: skip
        elif len(added) == 2:
            self._say(f"added the mirrored pair {added[0]} / {added[1]}", None, error=False,
                      where=where)  # fmt: skip
        self.frame("iso")
        return None

    def delete(self, client: Any = None) -> str | None:
        return self._guard(lambda: self.session.delete(), client, self.panels.palette_msg)

    def mirror(self, client: Any = None) -> str | None:
        return self._guard(lambda: self.session.mirror(), client, self.panels.palette_msg)

    def set_mirror_edits(self, on: bool) -> None:
        self.session.mirror_edits = bool(on)

    def select_from_gui(self, value: str) -> None:
        if getattr(self.panels._updating, "on", False):
            return
        sel = None if value == "(none)" else value
        self._guard(lambda: self.session.select(sel))

    def set_field(self, module_id: str, path: str, value: Any) -> str | None:
        """A Properties edit: the error text (shown under the field) or None."""
        try:
            self.session.set_field(module_id, path, value)
            return None
        except AssemblyError as e:  # shown under the field: drop the file path, keep the rest
            return str(e).split(": ", 1)[-1] if e.file else str(e)
        except StripsynthError as e:
            return str(e)

    def set_flight(self, key: str, value: Any) -> str | None:
        return self._guard(lambda: self.session.set_flight(key, value))

    def set_design(self, path: str, value: Any) -> str | None:
        return self._guard(lambda: self.session.set_design(path, value))

    def undo(self) -> None:
        self.session.undo()

    def redo(self) -> None:
        self.session.redo()

    # ------------------------------------------------------------------ view
    def set_preview(self, deflections: dict[str, float]) -> None:
        with self._ui:
            self.scene.set_preview(deflections)

    def set_strips_visible(self, on: bool) -> None:
        with self._ui:
            if self.scene.strips is not None:
                self.scene.strips.visible = bool(on)

    def _on_click(self, module_id: str) -> None:
        self._guard(lambda: self.session.select(module_id))

    async def _on_drag(self, module_id: str, e: Any) -> None:
        """Move the module with the pointer, highlight the port it would snap to; on release
        hand the drop to a pool thread (the edit validates geometry: not for the event loop)."""
        s = self.session
        try:
            if e.phase == "start":
                if module_id == s.assembly.modules[0].id:
                    return  # the root stays where it is (it defines the body axes)
                ac = s.aircraft()
                t = s.assembly.module(module_id).type
                ports = s._ops.free_ports(ac, t, exclude=module_id)
                pts = [ac.ports[tuple(a.split(".", 1))] for a in ports]
                self._drag[module_id] = {
                    "start": np.array(e.start_position, float),
                    "join": s.join_point(module_id),
                    "off": np.zeros(3),
                }
                self.scene.show_ports(np.array(pts) if pts else None)
                return
            d = self._drag.get(module_id)
            if d is None:
                return
            d["off"] = world_to_body(np.array(e.end_position, float) - d["start"])
            if e.phase == "update":
                self.scene.move_module(module_id, d["off"])
                cand = s.candidate_port(module_id, d["join"] + d["off"])
                self.scene.show_candidate(cand.position if cand is not None else None)
                return
            # end
            self._drag.pop(module_id, None)
            self.scene.show_ports(None)
            self.scene.show_candidate(None)
            pos = d["join"] + d["off"]
            loop = asyncio.get_running_loop()
            loop.run_in_executor(None, self.drop, module_id, pos, e.client)
        except Exception:
            log.error("drag failed:\n%s", traceback.format_exc())

    def drop(self, module_id: str, position, client: Any = None) -> str | None:
        """Release a dragged module with its join point at ``position`` (body axes)."""
        err = self._guard(lambda: self.session.drag_release(module_id, position), client,
                          self.panels.palette_msg)  # fmt: skip
        if err is not None:
            with self._ui:
                self.scene.reset_offset(module_id)
        return err

    # ------------------------------------------------------------------ files
    def file_action(self, label: str, client: Any = None, overwrite: bool = False) -> str | None:
        """``New``, ``Save`` (the opened file, if it lies in the workspace) or "Save as" (the file
        name typed into "Save as name", inside the workspace; an existing file other than the
        opened one is overwritten only with ``overwrite``, which the confirmation dialog
        gives). Returns the error / question shown, or None."""
        s, where = self.session, self.panels.file_msg
        if label == "New":
            return self._guard(s.new, client, where)
        if label == "Save":
            return self._guard(lambda: self._saved(s.save(self.workspace.check_save(s.path)),
                                                   client), client, where)  # fmt: skip
        if label == "Save as":
            name = self.panels.save_path.value
            try:
                path = self.workspace.target(name)
            except WorkspaceError as e:
                self._say(str(e), client, where=where)
                return str(e)
            same = s.path is not None and path.resolve() == Path(s.path).resolve()
            if path.exists() and not same and not overwrite:
                msg = f"{path.name} exists in the workspace: confirm to overwrite it"
                self._say(msg, client, where=where)
                if client is not None:
                    self._confirm_overwrite(client, path.name)
                return msg
            return self._guard(lambda: self._saved(s.save(path), client), client, where)
        raise ValueError(label)

    def _confirm_overwrite(self, client: Any, name: str) -> None:
        """A per-tab dialog: overwrite ``name`` (if the name field still says so) or not."""
        with client.gui.add_modal(f"Overwrite {name}?") as modal:
            client.gui.add_markdown(f"`{name}` already exists in `{self.workspace.root}`.")

            def yes(_e) -> None:
                modal.close()
                with contextlib.suppress(WorkspaceError):  # the name was edited meanwhile
                    if self.workspace.target(self.panels.save_path.value).name != name:
                        return
                    self.file_action("Save as", client, overwrite=True)

            client.gui.add_button("Overwrite", color="red").on_click(yes)
            client.gui.add_button("Cancel").on_click(lambda _e: modal.close())

    def _saved(self, path: Path, client: Any) -> None:
        self._say(f"saved {path}", client, error=False, where=self.panels.file_msg)

    def open_upload(self, uploaded: Any, client: Any = None) -> str | None:
        """An uploaded assembly file (size-limited, same validation as the CLI)."""
        return self._guard(lambda: self.session.open_bytes(uploaded.name, uploaded.content),
                           client, self.panels.file_msg)  # fmt: skip

    def download(self, kind: str, client: Any = None) -> str | None:
        def go() -> None:
            data = self.session.export(kind)
            name = self.session.export_filename(kind)
            self.last_download = (name, data)
            if client is not None:
                client.send_file_download(name, data, save_immediately=True)

        return self._guard(go, client, self.panels.file_msg)

    # ------------------------------------------------------------------ AVL comparison
    def avl_reference(self, result: Any) -> dict[str, tuple[float, float]] | None:
        """(our inviscid, AVL) derivatives of ``result``'s assembly if "Verify with AVL" has run
        on it (the like-for-like pair: AVL has no profile drag or viscous lift slope)."""
        hit = self._avl.get(id(result.assembly)) if result is not None else None
        if hit is None or hit[0] is not result.assembly:
            return None
        rows = getattr(hit[1], "derivatives", ())
        return {r.key: (r.ours, r.avl) for r in rows} or None

    def verify_avl(self, client: Any = None, wait: bool = False) -> None:
        """Run the AVL comparison (OptVL, seconds) on a background thread; the Derivatives
        table then gets an AVL column. ``wait`` joins it (tests)."""
        md = self.panels.avl_status
        if self._avl_busy:
            return
        try:
            from app.compare import compare_assembly
        except Exception as e:
            self._say(f"AVL comparison unavailable: {e}", client, where=md)
            return
        r = self.session.valid_result
        if r is None or r.aero is None:
            self._say("no valid analysis to compare", client, where=md)
            return
        self._avl_busy = True
        md.content = "running AVL…"

        def run() -> None:
            try:
                comp = compare_assembly(r.assembly, model=r.aero.model)[0]
                self._avl[id(r.assembly)] = (r.assembly, comp)
                md.content = (
                    "AVL comparison done: AVL run like for like with our inviscid model (thin-"
                    "airfoil sections, no profile drag); the diff column compares those two"
                )
                self._rerender()
            except Exception as e:
                log.error("%s", traceback.format_exc())
                self._say(f"AVL comparison failed: {e}", client, where=md)
            finally:
                self._avl_busy = False

        t = threading.Thread(target=run, name="stripsynth-avl", daemon=True)
        t.start()
        if wait:
            t.join()

    # ------------------------------------------------------------------ recovery
    def offer_recovery(self, rec: Recovery) -> None:
        """Ask every (current and future) tab whether to restore ``rec``."""
        self._pending_recovery = rec
        for client in self.server.get_clients().values():
            self._show_recovery(client)

    def _on_connect(self, client: Any) -> None:
        if self._pending_recovery is not None:
            self._show_recovery(client)

    def _show_recovery(self, client: Any) -> None:
        rec = self._pending_recovery
        if rec is None or client.client_id in self._modals:
            return
        with client.gui.add_modal("Restore unsaved changes?") as modal:
            client.gui.add_markdown(f"Found {rec.describe()}.")
            client.gui.add_button("Restore").on_click(lambda _e: self.resolve_recovery(True))
            client.gui.add_button("Discard").on_click(lambda _e: self.resolve_recovery(False))
        self._modals[client.client_id] = modal

    def resolve_recovery(self, restore: bool) -> None:
        rec, self._pending_recovery = self._pending_recovery, None
        for m in self._modals.values():
            with contextlib.suppress(Exception):
                m.close()
        self._modals.clear()
        if rec is None:
            return
        if restore:
            self._guard(lambda: self.session.restore(rec))
        else:
            with contextlib.suppress(OSError):
                rec.path.unlink()


def _session_for(path_or_assembly: Any, recovery: RecoveryStore | bool | None) -> Session:
    return Session(path_or_assembly, recovery=recovery, start=False)


def create_app(
    path_or_assembly: Any = None,
    host: str = "127.0.0.1",
    port: int = 0,
    *,
    recovery: RecoveryStore | bool | None = True,
    offer_recovery: bool = True,
    token: str | None = None,
    workspace: str | os.PathLike | None = None,
) -> StripsynthApp:
    """A running app (non-blocking) on ``host:port`` (0: a free port; see ``.port``/``.url``).
    ``recovery``: a RecoveryStore, True (default directory) or False/None (no autosave).
    ``token``: put the access-token gate in front (required for a non-loopback ``host``).
    ``workspace``: the directory saves are confined to (default: see :mod:`app.workspace`)."""
    session = _session_for(path_or_assembly, recovery)
    ws = Workspace.for_file(session.path, workspace)
    app = StripsynthApp(session, host=host, port=port, token=token, workspace=ws)
    if offer_recovery:
        rec = session.find_recovery()
        if rec is not None:
            app.offer_recovery(rec)
    return app


def serve(
    path: str | os.PathLike | None = None,
    host: str = "127.0.0.1",
    port: int = 8080,
    open_recovery: bool | None = None,
    *,
    token: str | None = None,
    workspace: str | os.PathLike | None = None,
) -> None:
    """Run the configurator until Ctrl+C. ``open_recovery``: None asks in the browser when a
    recovery file exists, True restores it at once, False ignores (keeps) it. A non-loopback
    ``host`` gets a fresh access token unless ``token`` gives one; ``token`` on loopback turns
    the gate on too."""
    from app.gate import new_token

    if token is None and not is_loopback(host):
        require_aiohttp()  # refuse before generating a token nobody could use
        token = new_token()
    app = create_app(path, host=host, port=port, offer_recovery=False, token=token,
                     workspace=workspace)  # fmt: skip
    rec = app.session.find_recovery()
    if rec is not None:
        print(f"stripsynth: found {rec.describe()}")
        if open_recovery is True:
            app.session.restore(rec)
            app._pending_recovery = None
            print("stripsynth: restored it (unsaved)")
        elif open_recovery is None:
            app.offer_recovery(rec)
            print("stripsynth: the browser will offer to restore it")
    print(f"stripsynth: serving {app.session.assembly.name!r} at {app.url}  (Ctrl+C to stop)")
    print(f"stripsynth: saves go to {app.workspace.root} (Save as takes a file name)")
    if not is_loopback(host):
        print(f"stripsynth: listening on {host}: reachable from other machines with the link "
              "above (it carries the access token; anyone with it can edit and save)")  # fmt: skip
        if host in ("0.0.0.0", "::"):
            print(f"stripsynth: from another machine use this machine's address instead of "
                  f"{'127.0.0.1' if host == '0.0.0.0' else '::1'}")  # fmt: skip
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        print("\nstripsynth: stopping")
    finally:
        app.stop()
