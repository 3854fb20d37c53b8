"""Real-browser tests of the configurator: headless Chromium (Playwright, system ``chromium``)
on the app started with :func:`app.server.create_app`.

What the browser shows is checked against what the session holds: pixel statistics in screen
regions computed by projecting the aircraft geometry with the same camera, golden images with a
tolerance (``tests/golden/README.md``; regenerate with ``scripts/regen_golden.py``), and the
panels' text.  One browser for the whole session; each test starts its own app.
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from app.screenshot import (
    Browser,
    SceneView,
    aircraft_points,
    camera_preset,
    compare_images,
    has_content,
    project_pose,
    render_views,
)

ROOT = Path(__file__).resolve().parent.parent
AIRCRAFT = ROOT / "assets" / "aircraft"
GOLDEN = Path(__file__).resolve().parent / "golden"
#: Size of the golden images and of the pixel-statistics renders (width, height).
GOLDEN_SIZE = (640, 400)
GOLDEN_VIEWS = ("top", "iso")
#: Golden tolerance: mean |difference| per channel, and the fraction of pixels that may differ
#: by more than 48 in some channel (anti-aliasing and rasteriser changes between Chromium builds).
GOLDEN_MEAN, GOLDEN_FRACTION = 3.0, 0.015
SIZE = (960, 600)  # interaction tests (panel visible while clicking)
TIMEOUT = 60.0

ROWS_JS = """() => Array.from(document.querySelectorAll('tr'))
  .map(r => Array.from(r.cells).map(c => c.innerText.trim()))"""


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="session")
def browser() -> Iterator[Browser]:
    with Browser() as b:
        yield b


@contextmanager
def running(path_or_assembly):
    """The app on a free port (no autosave, no recovery prompt), stopped afterwards."""
    from app.server import create_app

    app = create_app(path_or_assembly, port=0, recovery=False, offer_recovery=False)
    try:
        assert app.wait_idle(TIMEOUT)
        yield app
    finally:
        app.stop()


@contextmanager
def opened(browser: Browser, app, size=SIZE) -> Iterator[SceneView]:
    with browser.view(app.server, size, TIMEOUT) as v:
        yield v


# --------------------------------------------------------------------------- pixel classes


def _sat(img: np.ndarray) -> np.ndarray:
    a = img.astype(int)
    return a.max(axis=2) - a.min(axis=2)


def orange_like(img: np.ndarray) -> np.ndarray:
    """Control surfaces, ``COLOR_CONTROL`` (255, 140, 0) under the scene lights."""
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return (r > 120) & (g > 0.35 * r) & (g < 0.75 * r) & (b < 0.35 * g)


def strip_like(img: np.ndarray) -> np.ndarray:
    """Strip lines: the saturated colours of the cl ramp (unlit line material)."""
    return (_sat(img) > 70) & ~orange_like(img)


def surface_like(img: np.ndarray) -> np.ndarray:
    """Lifting-surface mesh, ``COLOR_SURFACE`` (185, 195, 210) shaded: bluish light grey."""
    a = img.astype(int)
    m = a.mean(axis=2)
    return (_sat(img) < 45) & (m > 110) & (m < 240) & (a[..., 2] >= a[..., 0])


def body_like(img: np.ndarray) -> np.ndarray:
    """Booms and pod, ``COLOR_BODY`` (95, 95, 105) shaded: dark grey."""
    return (_sat(img) < 35) & (img.astype(int).mean(axis=2) < 125)


def _mask(poly: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    from matplotlib.path import Path as MplPath

    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    inside = MplPath(poly).contains_points(np.c_[xx.ravel() + 0.5, yy.ravel() + 0.5])
    return inside.reshape(h, w)


def _panel_region(panel, span=(0.15, 0.85), chord=(0.0, 1.0)) -> np.ndarray:
    """Body-axis corners of a sub-rectangle of a panel (span and chord fractions)."""
    a, b, c = np.asarray(panel.le_start, float), np.asarray(panel.le_end, float), panel.chord_vec
    pts = []
    for s, f in (
        (span[0], chord[0]),
        (span[1], chord[0]),
        (span[1], chord[1]),
        (span[0], chord[1]),
    ):
        le = a + s * (b - a)
        ch = panel.chord_start + s * (panel.chord_end - panel.chord_start)
        pts.append(le + f * ch * c)
    return np.array(pts)


def _to_world(p: np.ndarray) -> np.ndarray:
    from app.scene import BODY_TO_WORLD

    return np.asarray(p, float) @ BODY_TO_WORLD.T


class Shot:
    """A render with the camera it was taken with: fractions of pixel classes in projected
    body-axis regions."""

    def __init__(self, img: np.ndarray, pose, size):
        self.img, self.pose, self.size = img, pose, size

    def px(self, body_pts: np.ndarray) -> np.ndarray:
        return project_pose(_to_world(body_pts), self.pose, self.size)

    def fraction(self, cls, body_poly: np.ndarray) -> float:
        m = _mask(self.px(body_poly), self.img.shape[:2])
        assert m.sum() >= 6, "region too small to judge"
        return float(cls(self.img)[m].mean())

    def window(self, cls, body_pt: np.ndarray, r: int = 2) -> float:
        u, v = self.px(np.asarray(body_pt, float)[None])[0].round().astype(int)
        return float(cls(self.img[v - r : v + r + 1, u - r : u + r + 1]).mean())


def _lifting_from_above(aircraft):
    """Panels seen from above (not fins)."""
    return [p for p in aircraft.panels if abs(p.span_vec[2]) < 0.8]


# --------------------------------------------------------------------------- reference aircraft


@pytest.mark.parametrize("name", ["3seg_twin", "5seg_twin", "5seg_vtail"])
def test_reference_aircraft_render(browser, name):
    """Top view: strip colours over the front of every lifting panel, the surface colour
    behind them, control surfaces orange, booms/pod dark, background around; both presets
    match their golden image."""
    from geometry.assembly import load_assembly
    from geometry.layout import build_aircraft

    asm = load_assembly(AIRCRAFT / f"{name}.toml")
    ac = build_aircraft(asm)
    imgs = render_views(asm, GOLDEN_VIEWS, GOLDEN_SIZE, TIMEOUT, browser=browser)
    pose = camera_preset("top", aircraft_points(ac), aspect=GOLDEN_SIZE[0] / GOLDEN_SIZE[1])
    shot = Shot(imgs["top"], pose, GOLDEN_SIZE)

    for p in _lifting_from_above(ac):
        where = f"{p.module_id} ({p.kind})"
        # chordwise strip ticks (0.7 strip width wide) over the front half of the chord
        assert shot.fraction(strip_like, _panel_region(p, chord=(0.08, 0.42))) > 0.1, where
        hinge = 1.0 - (p.control.chord_fraction if p.control else 0.0)
        if hinge - 0.05 > 0.6:
            rear = _panel_region(p, chord=(0.58, hinge - 0.05))
            assert shot.fraction(surface_like, rear) > 0.5, where
        if p.control is not None:
            ctrl = _panel_region(p, span=(0.2, 0.8), chord=(hinge + 0.06, 0.94))
            assert shot.fraction(orange_like, ctrl) > 0.5, where
    for b in ac.bodies:
        mid = 0.5 * (np.asarray(b.start) + np.asarray(b.end))
        assert shot.window(body_like, mid, r=1) > 0.5, f"{b.module_id} ({b.kind})"
    # nothing coloured outside the aircraft: the image corners are background / grid
    for corner in (imgs["top"][:20, :20], imgs["top"][-20:, -20:], imgs["iso"][:20, :20]):
        assert not (strip_like(corner) | orange_like(corner) | body_like(corner)).any()
    assert has_content(imgs["iso"], min_fraction=0.05)

    for view, img in imgs.items():
        golden = GOLDEN / f"{name}_{view}.png"
        assert golden.exists(), f"missing {golden.name}: run scripts/regen_golden.py"
        import imageio.v3 as iio

        mean, frac = compare_images(img, iio.imread(golden)[..., :3])
        if mean > GOLDEN_MEAN or frac > GOLDEN_FRACTION:
            _keep(img, golden.stem)
            pytest.fail(
                f"{golden.name}: mean |diff| {mean:.2f} (max {GOLDEN_MEAN}), {100 * frac:.2f} % "
                f"pixels off (max {100 * GOLDEN_FRACTION:.1f} %); actual written to "
                f"tests/_failed/{golden.name}. If the change is intended: scripts/regen_golden.py"
            )


# --------------------------------------------------------------------------- interactions


def _rows(page) -> dict[str, list[str]]:
    """Every table row of the page by its first cell (the Derivatives tab must be open)."""
    return {r[0]: r[1:] for r in page.evaluate(ROWS_JS) if r}


def _span_and_clp(page) -> tuple[float, float]:
    rows = _rows(page)
    b = float(rows["S / b / c"][0].split("/")[1])
    return b, float(rows["Clp"][0])


def _field(page, label: str):
    """The input of a labelled panel row (viser 1.1.1's text inputs do not carry the id their
    label points at, so ``get_by_label`` finds nothing)."""
    row = page.locator(".mantine-Flex-root").filter(
        has=page.locator("label").filter(has_text=re.compile(f"^{re.escape(label)}$"))
    )
    return row.locator("input")


def _wait(pred, timeout=TIMEOUT, what="condition"):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        v = pred()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


FAILED_DIR = Path(__file__).resolve().parent / "_failed"


def _keep(img: np.ndarray, name: str) -> str:
    """Write ``img`` to ``tests/_failed/<name>.png`` for a failure message."""
    from app.screenshot import write_png

    FAILED_DIR.mkdir(exist_ok=True)
    (FAILED_DIR / ".gitignore").write_text("*\n")  # never committed by accident
    return str(write_png(img, FAILED_DIR / f"{name}.png").relative_to(ROOT))


def assert_same_picture(a: np.ndarray, b: np.ndarray, name: str) -> None:
    """Two renders of the same state agree, within the golden tolerance: it covers the
    one-pixel edge noise seen between renders of one state (up to 0.8 % of the pixels, on the
    thin strip ticks and edges); a module more or less changes several percent, and the tests
    check the regions where a module should or should not be as well."""
    mean, frac = compare_images(a, b)
    if mean > GOLDEN_MEAN or frac > GOLDEN_FRACTION:
        pytest.fail(
            f"pictures differ: mean |diff| {mean:.2f}, {100 * frac:.2f} % pixels off; see "
            f"{_keep(a, name + '_a')} and {_keep(b, name + '_b')}"
        )


def _scene_shot(v: SceneView, pose) -> np.ndarray:
    """The scene alone (panel hidden), settled, with ``pose``; the panel is shown again."""
    v.page.mouse.move(1, 1)
    v.set_panel_visible(False)
    v.set_camera(pose)
    img = v.wait_stable(has_content)
    v.set_panel_visible(True)
    return img


def _tip_strips(shot: Shot, ac0, half: float) -> list[str]:
    """The sides ("left", "right") that show strip ticks just beyond ``ac0``'s wing tips."""
    chord = ac0.panels[0].chord_start
    x0, x1 = -0.1 * chord, -0.4 * chord  # the front of the chord, where the ticks are
    beyond = {
        side: np.array(
            [
                [x0, s * (half + 0.1), 0],
                [x0, s * (half + 0.4), 0],
                [x1, s * (half + 0.4), 0],
                [x1, s * (half + 0.1), 0],
            ]
        )
        for side, s in (("left", -1), ("right", 1))
    }
    return [side for side, poly in beyond.items() if shot.fraction(strip_like, poly) > 0.1]


def test_add_wing_segment_button(browser):
    """Clicking "Add wing segment" with "Edit mirrored pairs together" ticked (the default)
    adds a segment at both tips: strips appear beyond both, the Derivatives panel shows the
    span grown by two segments and a stronger roll damping. Unticked, one click adds one
    segment at one tip and the panel says the aircraft is now asymmetric."""
    with running(AIRCRAFT / "3seg_twin.toml") as app, opened(browser, app) as v:
        ac0 = app.session.aircraft()
        half = ac0.reference.b / 2
        pts = np.vstack(
            [aircraft_points(ac0), _to_world([[0, -half - 1.05, 0], [0, half + 1.05, 0]])]
        )
        pose = camera_preset("top", pts, aspect=SIZE[0] / SIZE[1])
        before = Shot(_scene_shot(v, pose), pose, SIZE)
        assert _tip_strips(before, ac0, half) == []
        v.page.get_by_role("tab", name="Derivatives").click()
        b0, clp0 = _wait(lambda: _span_and_clp(v.page), what="derivatives table")
        assert b0 == pytest.approx(ac0.reference.b, abs=1e-3)

        n0 = len(app.session.assembly.modules)
        v.page.get_by_role("button", name="Add wing segment").click()
        _wait(lambda: len(app.session.assembly.modules) == n0 + 2, what="the new pair")
        assert app.wait_idle(TIMEOUT)
        b1, clp1 = _wait(lambda: (r := _span_and_clp(v.page))[0] != b0 and r, what="new span")
        assert b1 == pytest.approx(b0 + 1.0, abs=1e-3)  # two segments of the default 0.5 m
        assert clp1 < clp0 < 0  # more roll damping with the longer wing
        assert v.page.get_by_text("added the mirrored pair").is_visible()
        after = Shot(_scene_shot(v, pose), pose, SIZE)
        assert _tip_strips(after, ac0, half) == ["left", "right"]

        # without mirrored editing: one segment, and the panel says the aircraft is asymmetric
        app.undo()  # (the Undo button sits in the collapsed File folder)
        _wait(lambda: len(app.session.assembly.modules) == n0, what="undo")
        v.page.get_by_label("Edit mirrored pairs together").uncheck()
        _wait(lambda: not app.session.mirror_edits, what="mirroring off")
        v.page.get_by_role("button", name="Add wing segment").click()
        _wait(lambda: len(app.session.assembly.modules) == n0 + 1, what="the new module")
        assert app.wait_idle(TIMEOUT)
        v.page.locator("span").filter(
            has_text=re.compile(r"now asymmetric \(CG y = [-+]0\.\d{3} m")
        ).first.wait_for()
        status = v.page.get_by_text(re.compile(r"asymmetric.*: CG y ="))
        _wait(lambda: status.count() >= 1, what="the status line's asymmetry note")
        one = Shot(_scene_shot(v, pose), pose, SIZE)
        grown = _tip_strips(one, ac0, half)
        assert len(grown) == 1, grown
        assert app.session.last_added[0].startswith(grown[0])


TIP_EXTRA = """
[[module]]
id = "extra"
type = "wing_segment"
position = [0.55, 1.0, 0.0]
"""


def test_drag_attaches_and_delete_restores(browser, tmp_path):
    """A detached segment dragged with the mouse onto the free right-tip port attaches there;
    deleting it gives the picture of the aircraft without it."""
    from geometry.assembly import load_assembly, own_join_port

    base = AIRCRAFT / "3seg_twin.toml"
    with_extra = tmp_path / "extra.toml"
    with_extra.write_text(base.read_text() + TIP_EXTRA)
    asm = load_assembly(with_extra)
    with running(asm) as app, opened(browser, app) as v:
        s = app.session
        ac = s.aircraft()
        assert "extra" in ac.unattached
        pts = np.vstack([aircraft_points(ac), _to_world([[0, 1.3, 0], [0, -1.3, 0]])])
        pose = camera_preset("top", pts, aspect=SIZE[0] / SIZE[1])
        v.set_panel_visible(False)  # the panel must not catch the mouse
        v.set_camera(pose)
        detached = _scene_shot(v, pose)
        v.set_panel_visible(False)

        panel = ac.detached_panels[0]
        grab = _panel_region(panel, span=(0.5, 0.5), chord=(0.45, 0.45))[0]
        grab_px = Shot(detached, pose, SIZE).px(grab[None])[0]
        # the segment's own mating port (its inner end) has to land on the host's port
        port = np.asarray(ac.ports[("right1", "right")], float)
        mine = np.asarray(ac.ports[("extra", own_join_port("wing_segment", "right"))], float)
        target = grab + (port - mine)
        target_px = Shot(detached, pose, SIZE).px(target[None])[0]
        page = v.page
        page.mouse.move(*grab_px)
        page.mouse.down()
        for k in range(1, 16):  # viser samples drags at ~20 Hz: move in visible steps
            page.mouse.move(*(grab_px + (target_px - grab_px) * k / 15))
            time.sleep(0.05)
        time.sleep(0.2)
        page.mouse.up()
        _wait(lambda: s.assembly.module("extra").attach == "right1.right", what="attach")
        assert app.wait_idle(TIMEOUT)
        attached = Shot(_scene_shot(v, pose), pose, SIZE)
        tip = s.aircraft().panels_of("extra")[0]
        assert attached.fraction(strip_like, _panel_region(tip, chord=(0.08, 0.42))) > 0.1
        old = _panel_region(panel, chord=(0.1, 0.9))
        assert attached.fraction(strip_like, old) == 0.0  # nothing left where it lay

        # delete it from the browser: select by clicking it, then the palette's Delete
        v.set_panel_visible(False)
        click = attached.px(_panel_region(tip, span=(0.6, 0.6), chord=(0.8, 0.8))[:1])[0]
        page.mouse.click(*click)
        _wait(lambda: s.selection == "extra", what="selection by click")
        v.set_panel_visible(True)
        page.get_by_role("button", name="Delete").click()
        _wait(lambda: "extra" not in s.assembly.ids, what="delete")
        assert app.wait_idle(TIMEOUT)
        deleted = _scene_shot(v, pose)
        gone = Shot(deleted, pose, SIZE)
        assert gone.fraction(strip_like, _panel_region(tip, chord=(0.08, 0.42))) == 0.0

    with running(base) as app0, opened(browser, app0) as v0:
        reference = _scene_shot(v0, pose)
    assert_same_picture(deleted, reference, "drag_deleted")


def test_bad_field_value_shows_error_and_keeps_aircraft(browser):
    """Typing a negative span for the selected module shows the error next to the field; the
    assembly, the picture and the derivatives are unchanged."""
    with running(AIRCRAFT / "3seg_twin.toml") as app, opened(browser, app) as v:
        s, page = app.session, v.page
        ac = s.aircraft()
        pose = camera_preset("top", aircraft_points(ac), aspect=SIZE[0] / SIZE[1])
        before = _scene_shot(v, pose)
        asm0 = s.assembly
        page.get_by_role("tab", name="Derivatives").click()
        d0 = _wait(lambda: _span_and_clp(page), what="derivatives")

        # select right1 by clicking it in the scene (panel hidden so it cannot catch the click)
        v.set_panel_visible(False)
        right1 = ac.panels_of("right1")[0]
        page.mouse.click(
            *Shot(before, pose, SIZE).px(_panel_region(right1, (0.5, 0.5), (0.8, 0.8))[:1])[0]
        )
        _wait(lambda: s.selection == "right1", what="selection by click")
        assert app.wait_idle(TIMEOUT)
        selected = _scene_shot(v, pose)  # right1 highlighted
        assert compare_images(selected, before)[1] > 0.001
        page.get_by_role("tab", name="Properties").click()
        field = _field(page, "span [m]")
        _wait(lambda: field.count() == 1 and field.input_value() not in ("",), what="span field")
        field.fill("-1")
        field.press("Enter")
        err = page.get_by_text(re.compile(r"right1.*span.*out of range"))
        err.wait_for(state="visible", timeout=TIMEOUT * 1000)
        assert "(0, 5] m" in err.inner_text()

        assert s.assembly == asm0  # not applied
        assert app.wait_idle(TIMEOUT)
        page.get_by_role("tab", name="Derivatives").click()
        assert _wait(lambda: _span_and_clp(page), what="derivatives") == d0
        assert_same_picture(_scene_shot(v, pose), selected, "bad_value")


# --------------------------------------------------------------------------- first-user fixes


def _client_pose(v: SceneView):
    """The camera the browser reports (what the user sees)."""
    from app.screenshot import CameraPose

    cam = v.client.camera
    return CameraPose(
        np.asarray(cam.position, float),
        np.asarray(cam.look_at, float),
        np.asarray(cam.up_direction, float),
        float(cam.fov),
    )


def _framed(v: SceneView, ac, covered: float) -> tuple[float, float]:
    """(fraction of the free canvas width, of its height) the aircraft's projection spans;
    asserts it lies wholly inside the canvas left of the panel."""
    px = project_pose(aircraft_points(ac), _client_pose(v), SIZE)
    lo, hi = px.min(axis=0), px.max(axis=0)
    free = SIZE[0] - covered
    assert lo[0] >= -1 and lo[1] >= -1 and hi[0] <= free + 1 and hi[1] <= SIZE[1] + 1, (lo, hi)
    return float((hi[0] - lo[0]) / free), float((hi[1] - lo[1]) / SIZE[1])


def test_camera_frames_the_aircraft_and_view_buttons(browser):
    """A new tab starts with the whole aircraft framed beside the panel (filling most of the
    free width or height, not a quarter of it); Top / Side / Front point the camera along the
    body axes and still frame it; adding modules reframes the grown aircraft."""
    from app.scene import BODY_TO_WORLD

    with running(AIRCRAFT / "5seg_vtail.toml") as app, opened(browser, app) as v:
        ac = app.session.aircraft()
        covered = v.panel_width()
        # the first camera reports may predate the starting pose: wait for it to settle
        _wait(lambda: max(_framed_soft(v, ac, covered)) > 0.7, what="the starting view")
        axes = {"Top": (0, 0, -1), "Side": (0, -1, 0), "Front": (1, 0, 0)}  # body, to camera

        def looks_along(back) -> bool:
            pose = _client_pose(v)
            d = pose.position - pose.look_at
            return bool(np.allclose(d / np.linalg.norm(d), BODY_TO_WORLD @ back, atol=1e-3))

        for label, back in axes.items():
            v.page.get_by_role("button", name=label, exact=True).click()
            # the browser echoes fov and pose in separate messages: wait for the final pose
            _wait(
                lambda b=back: looks_along(b) and max(_framed_soft(v, ac, covered)) > 0.7,
                what=f"the {label} view",
            )
            fx, fy = _framed(v, ac, covered)
            assert max(fx, fy) > 0.7, (label, fx, fy)
        v.page.get_by_role("button", name="Fit", exact=True).click()
        time.sleep(0.5)
        n0 = len(app.session.assembly.modules)
        for _ in range(2):  # two pairs: the wing grows by 2 m, beyond the old framing
            v.page.get_by_role("button", name="Add wing segment").click()
        _wait(lambda: len(app.session.assembly.modules) == n0 + 4, what="two pairs")
        assert app.wait_idle(TIMEOUT)
        big = app.session.aircraft()
        _wait(lambda: max(_framed_soft(v, big, covered)) > 0.7, what="reframed")
        _framed(v, big, covered)


def _framed_soft(v: SceneView, ac, covered: float) -> tuple[float, float]:
    try:
        return _framed(v, ac, covered)
    except AssertionError:
        return (0.0, 0.0)


def test_cg_and_np_labels_do_not_overlap(browser):
    """The CG and NP labels, a few cm apart in space, are drawn apart on screen: rendered one
    at a time, the pixels each label covers do not meet (top and iso views)."""
    from app.scene import SceneView as AppScene

    with running(AIRCRAFT / "5seg_twin.toml") as app, opened(browser, app) as v:  # SM 10 %
        sc: AppScene = app.scene
        ac = app.session.aircraft()
        v.set_panel_visible(False)
        for view in ("top", "iso"):
            pose = camera_preset(view, aircraft_points(ac), aspect=SIZE[0] / SIZE[1])
            v.set_camera(pose)
            shots = {}
            for shown in ("none", "cg", "np"):
                sc.cg_label.visible = shown == "cg"
                sc.np_label.visible = shown == "np"
                app.server.flush()
                # a render request travels behind the visibility update on the same socket
                img = v.client.get_render(SIZE[1], SIZE[0], transport_format="png", timeout=30)
                shots[shown] = img[..., :3].astype(int)
            # near the two markers only: thin strip edges flicker by a pixel between renders
            aero = app.session.valid_result.aero
            mid = np.asarray(aero.mass.cg, float)
            u, w = Shot(shots["none"], pose, SIZE).px(mid[None])[0].round().astype(int)
            win = np.zeros(shots["none"].shape[:2], bool)
            win[max(w - 60, 0) : w + 60, max(u - 80, 0) : u + 80] = True
            # a label is a solid box; an opening drops the one-pixel flicker of strip edges
            from scipy.ndimage import binary_opening

            def label_px(img, none=shots["none"], win=win):
                d = (np.abs(img - none).max(axis=2) > 40) & win
                return binary_opening(d, structure=np.ones((3, 3), bool))

            cg, nps = label_px(shots["cg"]), label_px(shots["np"])
            assert cg.sum() > 30 and nps.sum() > 30, (view, cg.sum(), nps.sum())  # both drawn
            ys, xs = np.nonzero(cg)
            box_cg = (xs.min(), ys.min(), xs.max(), ys.max())
            ys, xs = np.nonzero(nps)
            box_np = (xs.min(), ys.min(), xs.max(), ys.max())
            apart = (
                box_cg[2] < box_np[0]
                or box_np[2] < box_cg[0]
                or box_cg[3] < box_np[1]
                or box_np[3] < box_cg[1]
            )
            if not apart:
                for k, img in shots.items():
                    _keep(img.astype(np.uint8), f"labels_{view}_{k}")
            assert apart, (view, box_cg, box_np)
        sc.cg_label.visible = sc.np_label.visible = True


def test_status_stays_in_sight_and_panel_hint(browser):
    """The status window (file name, "up to date") stays on screen while the panel is
    scrolled to its bottom; the palette shows the drag-and-drop hint without opening anything;
    the status names the opened file (what ``screenshot --panel`` shows)."""
    with running(AIRCRAFT / "3seg_twin.toml") as app, opened(browser, app) as v:
        page = v.page
        page.get_by_role("tab", name="Derivatives").click()
        status = page.get_by_text(re.compile(r"up to date \(\d+ ms\)"))
        status.wait_for()
        assert page.get_by_text("3seg_twin.toml", exact=True).is_visible()
        hint = page.get_by_text(re.compile(r"drag it onto a free port to attach it"))
        assert hint.is_visible()
        # scroll the control panel to its very end
        box = page.get_by_role("tab", name="Derivatives").bounding_box()
        page.mouse.move(box["x"] + 20, box["y"] + 60)
        for _ in range(30):
            page.mouse.wheel(0, 600)
        time.sleep(0.5)
        assert not hint.is_visible() or hint.bounding_box()["y"] < 0  # the panel did scroll
        sb = status.bounding_box()
        assert sb is not None and 0 <= sb["y"] and sb["y"] + sb["height"] <= SIZE[1]
        top = page.evaluate("(el) => document.elementFromPoint(el.x, el.y) !== null", sb)
        assert top


def test_rejected_value_shows_error_and_model_value(browser):
    """Typing an out-of-range span or "abc" shows the error under the field and puts the
    value the model uses back into the field."""
    with running(AIRCRAFT / "3seg_twin.toml") as app, opened(browser, app) as v:
        s, page = app.session, v.page
        s.select("right1")
        page.get_by_role("tab", name="Properties").click()
        field = _field(page, "span [m]")
        _wait(lambda: field.count() == 1 and field.input_value() == "0.5", what="span field")
        for typed, why in (("-0.3", r"right1.*span.*out of range"), ("abc", r"must be a number")):
            field.fill(typed)
            field.press("Enter")
            err = page.get_by_text(re.compile(why))
            err.wait_for(state="visible")
            _wait(lambda: field.input_value() == "0.5", what=f"the model's value after {typed}")
            assert s.assembly.module("right1").params.get("span", 0.5) == 0.5
        field.fill("0.6")
        field.press("Enter")
        _wait(lambda: s.assembly.module("right1").params.get("span") == 0.6, what="a good value")
        page.get_by_text(re.compile(r"must be a number")).wait_for(state="hidden")
