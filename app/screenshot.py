"""Screenshots of the app in a real headless browser (Chromium driven by Playwright).

The recipe (``shared/notes/viser.md`` §5): software WebGL via SwiftShader, no environment map
(its PMREM costs ~5 s on SwiftShader), the "software rendering" toast hidden with CSS, the first
frame discarded, then wait until two consecutive frames are identical.

Reusable pieces for the browser tests: :class:`Browser` (one Chromium, many pages),
:class:`SceneView` (one page on one viser server: camera, capture, wait, projection),
:func:`camera_preset` (iso/top/front/side framing a bounding box).
"""

from __future__ import annotations

import io
import math
import os
import shutil
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from geometry.errors import StripsynthError

if TYPE_CHECKING:
    import viser

    from geometry.aircraft import Aircraft
    from geometry.assembly import Assembly

VIEWS: tuple[str, ...] = ("iso", "top", "front", "side")

#: Explicit flags so the renderer is SwiftShader even on machines with a GPU (identical pixels).
BROWSER_ARGS: tuple[str, ...] = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-dev-shm-usage",
)

#: The client shows a "Software WebGL rendering detected" toast on every SwiftShader run.
HIDE_TOAST_CSS = ".mantine-Notifications-root{display:none !important}"

#: Toggles the control panel (the mantine Paper holding the connection status icon) and the
#: app's floating Status window (the Paper holding the "Status" tab, ``app.panels.STATUS_TAB``).
_PANEL_JS = """(hidden) => {
  const icon = document.querySelector('.tabler-icon-cloud-check, .tabler-icon-cloud-off');
  const panel = icon && icon.closest('.mantine-Paper-root');
  if (!panel) return false;
  const tab = [...document.querySelectorAll('[role=tab]')]
    .find(t => t.innerText.trim() === 'Status');
  const status = tab && tab.closest('.mantine-Paper-root');
  for (const p of [panel, status]) if (p) p.style.visibility = hidden ? 'hidden' : 'visible';
  return status ? 'both' : 'panel';
}"""

_INSTALL_HINT = (
    "install one with `apt-get install -y chromium` (Debian/Ubuntu), or "
    "`pip install playwright && playwright install chromium`, "
    "or point STRIPSYNTH_BROWSER at a Chromium/Chrome executable"
)


class BrowserNotFoundError(StripsynthError):
    """No Chromium-family browser (or no Playwright) is available for headless rendering."""


class RenderTimeoutError(StripsynthError):
    """The scene did not render or did not settle within the timeout."""


# --------------------------------------------------------------------------- browser discovery


def find_browser() -> str:
    """Path of a Chromium-family executable: ``$STRIPSYNTH_BROWSER``, then ``chromium`` /
    ``chromium-browser`` / ``google-chrome`` on ``PATH``, then Playwright's own download.

    Raises :class:`BrowserNotFoundError` naming how to install one."""
    env = os.environ.get("STRIPSYNTH_BROWSER")
    if env:
        if Path(env).is_file() and os.access(env, os.X_OK):
            return env
        raise BrowserNotFoundError(
            f"STRIPSYNTH_BROWSER={env} is not an executable; {_INSTALL_HINT}"
        )
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        found = shutil.which(name)
        if found:
            return found
    bundled = _playwright_bundled_chromium()
    if bundled:
        return bundled
    raise BrowserNotFoundError(f"no Chromium browser found; {_INSTALL_HINT}")


def _playwright_bundled_chromium() -> str | None:
    """Playwright's downloaded Chromium if ``playwright install chromium`` was run."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return None
    try:
        path = _acquire_playwright().chromium.executable_path
    except Exception:  # no driver / no browser download: treat as absent
        return None
    finally:
        _release_playwright()
    return path if path and Path(path).is_file() else None


def _require_playwright():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as e:
        raise BrowserNotFoundError(
            "headless rendering needs Playwright: `pip install playwright` "
            "(the browser itself: `apt-get install -y chromium`)"
        ) from e
    return sync_playwright


# --------------------------------------------------------------------------- camera


@dataclass(frozen=True)
class CameraPose:
    """A viser camera in world coordinates; ``fov`` vertical, radians."""

    position: np.ndarray
    look_at: np.ndarray
    up: np.ndarray
    fov: float = math.radians(40.0)


#: View direction (from the target towards the camera) and screen-up, in *body* axes
#: (x forward, y right, z down).  "side" looks at the left side; "front" from ahead.
_VIEW_DIRS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "iso": ((-1.0, -1.0, -0.8), (0.0, 0.0, -1.0)),
    "top": ((0.0, 0.0, -1.0), (1.0, 0.0, 0.0)),
    "front": ((1.0, 0.0, 0.0), (0.0, 0.0, -1.0)),
    "side": ((0.0, -1.0, 0.0), (0.0, 0.0, -1.0)),
}

#: Body axes -> viser world (z up): a half turn about x.  Overridden by the app's own mapping
#: (``app.scene.BODY_TO_WORLD``) when it defines one, so screenshots frame what the app draws.
_DEFAULT_BODY_TO_WORLD = np.diag([1.0, -1.0, -1.0])


def body_to_world_matrix() -> np.ndarray:
    """The rotation the app uses to place body-axis geometry in the viser scene."""
    try:
        from app import scene as app_scene  # the app helper's module, optional here
    except Exception:
        return _DEFAULT_BODY_TO_WORLD
    m = getattr(app_scene, "BODY_TO_WORLD", None)
    return np.asarray(m, dtype=float) if m is not None else _DEFAULT_BODY_TO_WORLD


#: Vertical field of view per preset: narrow for the axis views, which then look nearly
#: orthographic (a wide angle makes the near wing tip loom in the side view).
PRESET_FOV: dict[str, float] = {
    "iso": math.radians(35.0),
    "top": math.radians(12.0),
    "front": math.radians(12.0),
    "side": math.radians(12.0),
}


def pose_wxyz(pose: CameraPose) -> np.ndarray:
    """The camera orientation viser derives from a pose (OpenCV: z forward, y down, x right)."""
    from viser import transforms as tf

    z = np.asarray(pose.look_at, float) - np.asarray(pose.position, float)
    z /= np.linalg.norm(z)
    y = -(np.asarray(pose.up, float) - (np.asarray(pose.up, float) @ z) * z)
    y /= np.linalg.norm(y)
    return tf.SO3.from_matrix(np.stack([np.cross(y, z), y, z], axis=1)).wxyz


def project_pose(points: np.ndarray, pose: CameraPose, size: tuple[int, int]) -> np.ndarray:
    """Pixel coordinates (N, 2) of world ``points`` seen by ``pose`` in an image of ``size``."""
    return project(points, pose.position, pose_wxyz(pose), pose.fov, size)


def box_corners(lo: Iterable[float], hi: Iterable[float]) -> np.ndarray:
    """The 8 corners (8, 3) of the axis-aligned box ``lo..hi``."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )


def camera_preset(
    view: str,
    points: np.ndarray,
    aspect: float = 1.6,
    fov: float | None = None,
    margin: float = 1.06,
    body_to_world: np.ndarray | None = None,
) -> CameraPose:
    """Camera for a preset view framing points, so the aircraft fills the picture.

    The camera looks along the preset direction; its target is moved sideways until the points'
    projection is centred, and its distance is the smallest at which every point is inside the
    frustum (times ``margin``).

    Parameters
    ----------
    view : {"iso", "top", "front", "side"}
    points : ndarray
        (N, 3) world-space points to frame [m].
    aspect : float
        Image width / height.
    fov : float, optional
        Vertical field of view [rad] (default the preset's).
    margin : float
        Distance factor beyond the tightest frame.
    body_to_world : ndarray, optional
        (3, 3) body-to-world rotation of the preset directions (default the half turn about x,
        as ``app.scene.BODY_TO_WORLD``).

    Returns
    -------
    CameraPose
    """
    if view not in _VIEW_DIRS:
        raise StripsynthError(f"unknown view '{view}' (choose from {', '.join(VIEWS)})")
    fov = PRESET_FOV[view] if fov is None else fov
    r = _DEFAULT_BODY_TO_WORLD if body_to_world is None else np.asarray(body_to_world, float)
    pts = np.asarray(points, float).reshape(-1, 3)
    back, up = (r @ np.asarray(v, float) for v in _VIEW_DIRS[view])
    back /= np.linalg.norm(back)
    up = up - (up @ back) * back
    up /= np.linalg.norm(up)
    right = np.cross(-back, up)
    tan_v = math.tan(fov / 2)
    tan_h = tan_v * aspect
    center = 0.5 * (pts.min(axis=0) + pts.max(axis=0))

    def fit(center: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        rel = pts - center
        x, y, z = rel @ right, rel @ up, rel @ back
        # a point at depth (dist - z) is inside if |x| <= tan_h * depth and |y| <= tan_v * depth
        dist = max(float(np.max(np.maximum(np.abs(x) / tan_h, np.abs(y) / tan_v) + z)), 1e-3)
        depth = dist - z
        return dist, x / (depth * tan_h), y / (depth * tan_v)  # normalised image coordinates

    for _ in range(6):  # centre the projection (perspective makes it lopsided); converges fast
        dist, u, v = fit(center)
        du, dv = 0.5 * (u.max() + u.min()), 0.5 * (v.max() + v.min())
        center = center + (right * du * tan_h + up * dv * tan_v) * dist
    dist = fit(center)[0]
    dist *= margin
    return CameraPose(position=center + dist * back, look_at=center, up=up, fov=fov)


def aircraft_points(aircraft: Aircraft, body_to_world: np.ndarray | None = None) -> np.ndarray:
    """World-space outline points (N, 3) of every panel and body the app draws (detached
    modules included): what a camera preset has to keep in the picture."""
    r = body_to_world_matrix() if body_to_world is None else np.asarray(body_to_world, float)
    pts: list[np.ndarray] = []
    panels = (*aircraft.panels, *getattr(aircraft, "detached_panels", ()))
    bodies = (*aircraft.bodies, *getattr(aircraft, "detached_bodies", ()))
    for p in panels:
        le0, le1, c = np.asarray(p.le_start, float), np.asarray(p.le_end, float), p.chord_vec
        pts += [le0, le1, le0 + p.chord_start * c, le1 + p.chord_end * c]
    for b in bodies:
        for end in (np.asarray(b.start, float), np.asarray(b.end, float)):
            pts += [end + d * b.diameter / 2 for d in np.vstack([np.eye(3), -np.eye(3)])]
    if not pts:
        return box_corners(-np.ones(3), np.ones(3))
    return np.asarray(pts) @ r.T


def project(points: np.ndarray, position, wxyz, fov: float, size: tuple[int, int]) -> np.ndarray:
    """Pixel coordinates ``(N, 2)`` of world ``points`` for a viser camera (OpenCV convention:
    camera x right, y down, z forward); ``size`` is (width, height) of the canvas."""
    from viser import transforms as tf

    w, h = size
    pc = (np.asarray(points, float).reshape(-1, 3) - np.asarray(position, float)) @ (
        tf.SO3(np.asarray(wxyz, float)).as_matrix()
    )  # R^T (p - t) for every row
    f = (h / 2) / math.tan(fov / 2)
    return np.stack([f * pc[:, 0] / pc[:, 2] + w / 2, f * pc[:, 1] / pc[:, 2] + h / 2], axis=1)


# --------------------------------------------------------------------------- browser + page


# Playwright's sync API runs one driver (and an asyncio loop) per thread, and a second
# ``sync_playwright().start()`` in the same thread fails; so every Browser of a thread shares
# one driver, started with the first and stopped with the last.
_PW_LOCK = threading.Lock()
_PW: dict[int, list] = {}  # thread id -> [Playwright, users]


def _acquire_playwright():
    sync_playwright = _require_playwright()
    tid = threading.get_ident()
    with _PW_LOCK:
        entry = _PW.get(tid)
        if entry is None:
            entry = _PW[tid] = [sync_playwright().start(), 0]
        entry[1] += 1
        return entry[0]


def _release_playwright() -> None:
    tid = threading.get_ident()
    with _PW_LOCK:
        entry = _PW.get(tid)
        if entry is None:
            return
        entry[1] -= 1
        if entry[1] <= 0:
            del _PW[tid]
            entry[0].stop()


class Browser:
    """One headless Chromium for many pages (the tests share one per session).

    Use as a context manager, or call :meth:`close`."""

    def __init__(self, executable: str | None = None, args: Iterable[str] = BROWSER_ARGS):
        self.executable = executable or find_browser()
        self._pw = _acquire_playwright()
        self._closed = False
        try:
            self._browser = self._pw.chromium.launch(
                executable_path=self.executable, args=list(args)
            )
        except Exception as e:
            _release_playwright()
            raise BrowserNotFoundError(
                f"could not start {self.executable}: {str(e).splitlines()[0]}; {_INSTALL_HINT}"
            ) from e

    def view(
        self,
        server: viser.ViserServer,
        size: tuple[int, int] = (1280, 800),
        timeout: float = 60.0,
        url: str | None = None,
    ) -> SceneView:
        """Open ``server`` in a new page of ``size`` (width, height) and wait for its client.
        ``url``: the address to open (default: the server's own port on 127.0.0.1; the app's
        ``url`` when a token gate stands in front)."""
        return SceneView(self._browser, server, size, timeout, url)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._browser.close()
        finally:
            _release_playwright()

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class SceneView:
    """One browser page connected to one viser server, with its :attr:`client` handle."""

    def __init__(
        self,
        browser: Any,
        server: viser.ViserServer,
        size: tuple[int, int],
        timeout: float,
        url: str | None = None,
    ):
        self.server, self.size, self.timeout = server, (int(size[0]), int(size[1])), timeout
        self._status_window = True  # until a look finds none (set_panel_visible)
        self._context = browser.new_context(
            viewport={"width": self.size[0], "height": self.size[1]}, device_scale_factor=1
        )
        try:
            self.page = self._context.new_page()
            self.page.set_default_timeout(timeout * 1000)
            known = set(server.get_clients())
            self.page.goto(url or f"http://127.0.0.1:{server.get_port()}/")
            self.page.add_style_tag(content=HIDE_TOAST_CSS)
            self.client = self._wait_client(known)
            # camera (position, look-at) pairs as reported by the browser
            self._echo: list[np.ndarray] = []
            self.client.camera.on_update(
                lambda c: self._echo.append(np.array([c.position, c.look_at], float))
            )
            self.page.mouse.move(1, 1)  # a hovered gizmo is drawn highlighted
        except BaseException:
            self._context.close()
            raise

    def _wait_client(self, known: set[int]):
        t0 = time.monotonic()
        while time.monotonic() - t0 < self.timeout:
            new = [c for cid, c in self.server.get_clients().items() if cid not in known]
            if new:
                # the camera state arrives in the client's first message; wait for it
                cam = new[0].camera
                while time.monotonic() - t0 < self.timeout:
                    if cam._state.update_timestamp != 0.0:
                        return new[0]
                    time.sleep(0.02)
            time.sleep(0.02)
        raise RenderTimeoutError(f"the browser did not connect within {self.timeout:.0f} s")

    # ---- overlays

    def set_panel_visible(self, visible: bool) -> None:
        """Show or hide the control panel (hidden for clean scene shots)."""
        self.page.wait_for_selector(
            ".tabler-icon-cloud-check, .tabler-icon-cloud-off", state="attached"
        )
        found = self.page.evaluate(_PANEL_JS, not visible)
        t0 = time.monotonic()
        # the app's Status window may render a moment after the panel: look for it a little
        # while, once per page (a plain viser server has none)
        while found != "both" and self._status_window and time.monotonic() - t0 < 2.0:
            time.sleep(0.05)
            found = self.page.evaluate(_PANEL_JS, not visible)
        self._status_window = found == "both"

    def panel_width(self) -> float:
        """Width [px] of the control panel plus its margin to the right page edge (0 if none)."""
        js = """() => {
          const i = document.querySelector('.tabler-icon-cloud-check, .tabler-icon-cloud-off');
          const p = i && i.closest('.mantine-Paper-root'); if (!p) return 0;
          const r = p.getBoundingClientRect(); return window.innerWidth - r.left; }"""
        return float(self.page.evaluate(js))

    # ---- camera

    def set_camera(self, pose: CameraPose, settle_timeout: float = 10.0) -> None:
        """Move the client camera to ``pose`` exactly and wait until the browser reports it.

        viser skips assignments equal (``allclose``) to its record of the camera, and the
        client's own pose can drift from that record by a little (orbit controls, float32);
        so when the record already matches, the camera is nudged first, forcing a resend."""
        cam = self.client.camera
        target = np.asarray(pose.position, float)
        dist = max(1.0, float(np.linalg.norm(target - np.asarray(pose.look_at, float))))
        tol = 1e-5 * dist
        want = np.array([target, np.asarray(pose.look_at, float)])
        if (
            self._echo
            and np.abs(self._echo[-1] - want).max() < tol
            and np.isclose(cam.fov, pose.fov)
        ):
            return  # the browser is already there
        self._echo.clear()
        with self.server.atomic():
            if np.allclose(cam.position, target) or np.allclose(cam.look_at, pose.look_at):
                cam.position = target + 0.01 * dist
                cam.look_at = np.asarray(pose.look_at, float) + 0.01 * dist
            cam.fov = pose.fov
            cam.up_direction = pose.up
            cam.position = pose.position
            cam.look_at = pose.look_at
        self.server.flush()
        t0 = time.monotonic()
        while time.monotonic() - t0 < settle_timeout:
            if self._echo and np.abs(self._echo[-1] - want).max() < 1e-4 * dist:
                return
            time.sleep(0.02)
        # not fatal: the stability wait that follows still requires two identical frames

    def camera_preset(self, view: str, points: np.ndarray, **kw) -> CameraPose:
        """Set the ``view`` preset framing world ``points`` (N, 3); returns the pose."""
        pose = camera_preset(view, points, aspect=self.size[0] / self.size[1], **kw)
        self.set_camera(pose)
        return pose

    def project(self, points: np.ndarray) -> np.ndarray:
        """Page pixel coordinates of world ``points`` with the client's current camera."""
        cam = self.client.camera
        return project(points, cam.position, cam.wxyz, cam.fov, self.size)

    # ---- pixels

    def frame(self) -> np.ndarray:
        """The page as an (H, W, 3) uint8 array."""
        import imageio.v3 as iio

        png = self.page.screenshot(animations="disabled", caret="hide")
        return iio.imread(io.BytesIO(png))[..., :3]

    def wait_stable(
        self,
        predicate: Callable[[np.ndarray], bool] | None = None,
        timeout: float | None = None,
        interval: float = 0.1,
    ) -> np.ndarray:
        """Capture until two consecutive frames are identical (and satisfy ``predicate``).

        The first frame is always discarded: right after a change it may show a half-decoded
        scene or the previous camera."""
        timeout = self.timeout if timeout is None else timeout
        t0 = time.monotonic()
        self.frame()  # discard
        prev = None
        while time.monotonic() - t0 < timeout:
            time.sleep(interval)
            cur = self.frame()
            if (
                prev is not None
                and np.array_equal(cur, prev)
                and (predicate is None or predicate(cur))
            ):
                return cur
            prev = cur
        raise RenderTimeoutError(f"the scene did not settle within {timeout:.0f} s")

    def close(self) -> None:
        self._context.close()

    def __enter__(self) -> SceneView:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def has_content(img: np.ndarray, background: int = 245, min_fraction: float = 0.002) -> bool:
    """True if more than ``min_fraction`` of the pixels differ from a light background."""
    return bool((img.min(axis=2) < background).mean() > min_fraction)


def write_png(img: np.ndarray, out_png: str | os.PathLike) -> Path:
    """Write ``img`` as PNG atomically (temp file in the same directory, then rename)."""
    import imageio.v3 as iio

    from app.report import write_atomic

    return write_atomic(out_png, iio.imwrite("<bytes>", img, extension=".png"))


# --------------------------------------------------------------------------- the command


def _load(path_or_assembly: str | os.PathLike | Assembly) -> Assembly:
    if isinstance(path_or_assembly, (str, os.PathLike)):
        from geometry.assembly import load_assembly

        return load_assembly(path_or_assembly)
    return path_or_assembly


def scene_points(assembly: Assembly) -> np.ndarray:
    """World outline points of the aircraft the app will draw for ``assembly`` (body axes
    mapped with the app's own rotation)."""
    from geometry.layout import build_aircraft

    return aircraft_points(build_aircraft(assembly))


def render_views(
    path_or_assembly: str | os.PathLike | Assembly,
    views: Iterable[str] = ("iso",),
    size: tuple[int, int] = (1280, 800),
    timeout: float = 60.0,
    panel: bool = False,
    browser: Browser | None = None,
) -> dict[str, np.ndarray]:
    """The app's page for an assembly, one image per preset, from one app and one page.

    Parameters
    ----------
    path_or_assembly : str, os.PathLike or Assembly
        The assembly file (or a loaded assembly).
    views : iterable of str
        Presets ("iso", "top", "front", "side").
    size : (int, int)
        (width, height) of the page [px].
    timeout : float
        For the app's analysis and the stable frame [s].
    panel : bool
        Keep the GUI panel visible (the scene is framed beside it).
    browser : Browser, optional
        An open :class:`Browser` to reuse (default: one started and closed here).

    Returns
    -------
    dict of str to ndarray
        View -> (H, W, 3) uint8 RGB (see :func:`screenshot`).
    """
    views = tuple(views)
    for view in views:
        if view not in VIEWS:
            raise StripsynthError(f"unknown view '{view}' (choose from {', '.join(VIEWS)})")
    from app.server import create_app

    assembly = _load(path_or_assembly)
    points = scene_points(assembly)
    own = browser is None
    if own:
        browser = Browser()  # before the server: a missing browser fails fast
    app = None
    try:
        # no autosave and no recovery modal: a screenshot must not touch the user's recovery file
        # a path keeps its file name (the status line shows it); an Assembly is untitled
        src = path_or_assembly if isinstance(path_or_assembly, (str, os.PathLike)) else assembly
        app = create_app(src, host="127.0.0.1", port=0, recovery=False, offer_recovery=False)
        app.wait_idle(timeout)
        out = {}
        with browser.view(app.server, size, timeout) as v:
            v.set_panel_visible(panel)
            covered = v.panel_width() if panel else 0.0
            for view in views:
                v.set_camera(frame_beside_panel(view, points, v.size, covered))
                out[view] = v.wait_stable(has_content, timeout=timeout)
        return out
    finally:
        try:
            if app is not None:
                app.stop()
        finally:
            if own:
                browser.close()


def frame_beside_panel(view: str, points: np.ndarray, size: tuple[int, int], covered: float):
    """The ``view`` preset framed in the part of the page left of a panel ``covered`` px wide:
    fitted to the narrower aspect, then shifted so the aircraft is centred in that part.

    The shift is corrected on the projected points (a few passes): a sideways shift moves near
    points further than far ones, which pushed a wide aircraft's near wing tip under the panel
    in the iso view."""
    w, h = size
    free = max(w - covered, 0.3 * w)
    pose = camera_preset(view, points, aspect=free / h, margin=1.15 if covered > 0 else 1.06)
    if covered <= 0:
        return pose
    pts = np.asarray(points, float).reshape(-1, 3)
    position, look_at = np.asarray(pose.position, float), np.asarray(pose.look_at, float)
    f = (h / 2) / math.tan(pose.fov / 2)  # px per unit of tangent
    for _ in range(12):
        fwd = look_at - position
        dist = float(np.linalg.norm(fwd))
        right = np.cross(fwd / dist, pose.up)
        right /= np.linalg.norm(right)
        px = project_pose(pts, CameraPose(position, look_at, pose.up, pose.fov), size)
        lo, hi = px.min(axis=0), px.max(axis=0)
        du = 0.5 * (lo[0] + hi[0]) - free / 2  # > 0: the aircraft sits right of the centre
        too_big = (hi[0] - lo[0]) > 0.9 * free or (hi[1] - lo[1]) > 0.9 * h
        if abs(du) < 1.0 and not too_big:
            break
        shift = right * du / f * dist
        back = -fwd * (0.06 if too_big else 0.0)
        position, look_at = position + shift + back, look_at + shift
    return CameraPose(position, look_at, pose.up, pose.fov)


def render(
    path_or_assembly: str | os.PathLike | Assembly,
    view: str = "iso",
    size: tuple[int, int] = (1280, 800),
    timeout: float = 60.0,
    panel: bool = False,
    browser: Browser | None = None,
) -> np.ndarray:
    """The app's page for an assembly as one image (see :func:`screenshot`).

    Parameters
    ----------
    path_or_assembly : str, os.PathLike or Assembly
        The assembly file (or a loaded assembly).
    view : {"iso", "top", "front", "side"}
    size : (int, int)
        (width, height) of the page [px].
    timeout : float
        For the app's analysis and the stable frame [s].
    panel : bool
        Keep the GUI panel visible (the scene is framed beside it).
    browser : Browser, optional
        An open :class:`Browser` to reuse (default: one started and closed here).

    Returns
    -------
    ndarray
        (H, W, 3) uint8 RGB.
    """
    return render_views(path_or_assembly, (view,), size, timeout, panel, browser)[view]


def screenshot(
    path_or_assembly: str | os.PathLike | Assembly,
    out_png: str | os.PathLike,
    view: str = "iso",
    size: tuple[int, int] = (1280, 800),
    timeout: float = 60.0,
    panel: bool = False,
    browser: Browser | None = None,
) -> Path:
    """Render the app's scene for an assembly to a PNG file.

    Starts the app on a free loopback port, opens it in headless Chromium, hides the toast (and
    the control panel unless ``panel``), frames the aircraft with the ``view`` preset, waits for
    a stable frame, writes the PNG atomically and shuts everything down, also on error.

    Parameters
    ----------
    path_or_assembly : str, os.PathLike or Assembly
        The assembly file (or a loaded assembly).
    out_png : str or os.PathLike
    view : {"iso", "top", "front", "side"}
    size : (int, int)
        (width, height) of the page [px].
    timeout : float
        For the app's analysis and the stable frame [s].
    panel : bool
        Keep the GUI panel visible (the scene is framed beside it).
    browser : Browser, optional
        An open :class:`Browser` to reuse (default: one started and closed here).

    Returns
    -------
    Path
        ``out_png``.
    """
    return write_png(render(path_or_assembly, view, size, timeout, panel, browser), out_png)


def compare_images(a: np.ndarray, b: np.ndarray, threshold: int = 48) -> tuple[float, float]:
    """How far two same-sized RGB images differ (a size mismatch counts as totally different).

    Parameters
    ----------
    a, b : ndarray
        (H, W, 3) uint8.
    threshold : int
        A pixel differs when some channel differs by more than this.

    Returns
    -------
    mean_abs : float
        Mean absolute difference (0-255).
    fraction : float
        Fraction of the pixels that differ.
    """
    if a.shape != b.shape:
        return 255.0, 1.0
    d = np.abs(a[..., :3].astype(np.int16) - b[..., :3].astype(np.int16))
    return float(d.mean()), float((d.max(axis=2) > threshold).mean())
