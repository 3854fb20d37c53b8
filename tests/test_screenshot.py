"""Screenshot machinery: camera presets, browser discovery, and a real headless Chromium on a
plain viser scene (projection, stability wait, hidden overlays, atomic PNG)."""

from __future__ import annotations

import contextlib
import io
import math

import numpy as np
import pytest
import trimesh  # noqa: E402
import viser  # noqa: E402

from app import screenshot as shot
from app.screenshot import (
    PRESET_FOV,
    VIEWS,
    Browser,
    box_corners,
    camera_preset,
    has_content,
    project_pose,
    write_png,
)

# --------------------------------------------------------------------------- no browser


@pytest.mark.parametrize("view", VIEWS)
def test_preset_frames_the_box(view):
    lo, hi = np.array([-1.0, -3.0, -0.2]), np.array([0.5, 3.0, 0.4])
    size = (1280, 800)
    corners = box_corners(lo, hi)
    pose = camera_preset(view, corners, aspect=size[0] / size[1])
    px = project_pose(corners, pose, size)
    assert (
        np.all(px >= -0.5)
        and np.all(px[:, 0] <= size[0] + 0.5)
        and np.all(px[:, 1] <= size[1] + 0.5)
    )
    # tight: the box spans most of the limiting image dimension
    extent = px.max(axis=0) - px.min(axis=0)
    assert max(extent[0] / size[0], extent[1] / size[1]) > 0.85
    # centred: the projection's bounding box is in the middle of the image
    mid = 0.5 * (px.max(axis=0) + px.min(axis=0))
    np.testing.assert_allclose(mid, np.array(size) / 2, atol=0.01 * size[0])


def test_preset_directions():
    box = box_corners(-np.ones(3), np.ones(3))
    top = camera_preset("top", box)
    assert top.position[2] > 3 and np.allclose(top.position[:2], 0)  # world z is up
    front = camera_preset("front", box)
    assert front.position[0] > 3  # ahead of the aircraft (body x forward = world x)
    side = camera_preset("side", box)
    assert side.position[1] > 3  # body left (-y) is world +y with the half turn about x
    with pytest.raises(shot.StripsynthError, match="unknown view"):
        camera_preset("bottom", box)


def test_find_browser_error_names_the_install(monkeypatch):
    monkeypatch.delenv("STRIPSYNTH_BROWSER", raising=False)
    monkeypatch.setenv("PATH", "/nonexistent")
    monkeypatch.setattr(shot, "_playwright_bundled_chromium", lambda: None)
    with pytest.raises(shot.BrowserNotFoundError) as e:
        shot.find_browser()
    msg = str(e.value)
    assert "apt-get install -y chromium" in msg and "playwright install chromium" in msg
    assert "\n" not in msg


def test_find_browser_env_override(monkeypatch, tmp_path):
    exe = tmp_path / "chrome"
    exe.write_text("#!/bin/sh\n")
    exe.chmod(0o755)
    monkeypatch.setenv("STRIPSYNTH_BROWSER", str(exe))
    assert shot.find_browser() == str(exe)
    monkeypatch.setenv("STRIPSYNTH_BROWSER", str(tmp_path / "missing"))
    with pytest.raises(shot.BrowserNotFoundError, match="STRIPSYNTH_BROWSER"):
        shot.find_browser()


def test_write_png_is_atomic(tmp_path, monkeypatch):
    img = np.zeros((4, 5, 3), np.uint8)
    out = write_png(img, tmp_path / "sub" / "a.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(shot.os, "replace", boom)
    with pytest.raises(OSError):
        write_png(img + 1, out)
    assert sorted(p.name for p in out.parent.iterdir()) == ["a.png"]  # no temp file left


# --------------------------------------------------------------------------- real browser


@pytest.fixture(scope="module")
def browser():
    with Browser() as b:
        yield b


@pytest.fixture
def server():
    with contextlib.redirect_stdout(io.StringIO()):
        s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    s.scene.configure_environment_map(None)
    s.scene.world_axes.visible = False
    s.gui.configure_theme(show_logo=False, show_share_button=False)
    s.gui.add_button("Do nothing")
    yield s
    with contextlib.redirect_stdout(io.StringIO()):
        s.stop()


def _red(a: np.ndarray) -> np.ndarray:
    a = a.astype(int)
    return (a[..., 0] > 120) & (a[..., 0] - a[..., 1] > 50) & (a[..., 0] - a[..., 2] > 50)


def _blue(a: np.ndarray) -> np.ndarray:
    a = a.astype(int)
    return (a[..., 2] > 120) & (a[..., 2] - a[..., 0] > 50) & (a[..., 2] - a[..., 1] > 20)


def test_browser_projection_and_stability(browser, server):
    wing = trimesh.creation.box(extents=(1.2, 6.0, 0.15))
    wing.visual.vertex_colors = (220, 40, 40, 255)
    server.scene.add_mesh_trimesh("/wing", wing)
    marker = trimesh.creation.icosphere(radius=0.25)
    marker.visual.vertex_colors = (30, 60, 230, 255)
    server.scene.add_mesh_trimesh("/marker", marker, position=(0.0, 2.5, 0.4))
    size = (640, 400)
    with browser.view(server, size, timeout=60) as v:
        v.set_panel_visible(False)
        pose = v.camera_preset("iso", box_corners((-0.6, -3.0, -0.1), (0.6, 3.0, 0.7)), margin=2.0)
        img = v.wait_stable(lambda a: _red(a).mean() > 0.01 and _blue(a).any())
        assert img.shape == (size[1], size[0], 3)
        # the marker's centre, projected with the client camera, lands on blue pixels
        u, w = v.project(np.array([[0.0, 2.5, 0.4]]))[0].round().astype(int)
        assert _blue(img[w - 2 : w + 3, u - 2 : u + 3]).mean() > 0.8
        # the browser adopted the pose exactly: projecting with the pose alone agrees
        p = np.array([[0.0, 2.5, 0.4], [0.6, -3.0, -0.1]])
        np.testing.assert_allclose(project_pose(p, pose, size), v.project(p), atol=0.5)
        # the hidden panel and toast leave the top corners blank
        assert not has_content(img[: size[1] // 4, -size[0] // 3 :], min_fraction=0.0)
        assert not has_content(img[: size[1] // 4, : size[0] // 3], min_fraction=0.0)
        # two more captures of a settled scene are identical
        assert np.array_equal(v.frame(), v.frame())

        # removing the wing is seen
        server.scene.remove_by_name("/wing")
        img2 = v.wait_stable(lambda a: not _red(a).any())
        assert _blue(img2).any()


def test_top_view_puts_span_horizontal(browser, server):
    wing = trimesh.creation.box(extents=(1.2, 6.0, 0.15))
    wing.visual.vertex_colors = (220, 40, 40, 255)
    server.scene.add_mesh_trimesh("/wing", wing)
    size = (640, 400)
    with browser.view(server, size, timeout=60) as v:
        v.set_panel_visible(False)
        v.camera_preset("top", box_corners((-0.6, -3.0, -0.075), (0.6, 3.0, 0.075)))
        red = _red(v.wait_stable(lambda a: _red(a).mean() > 0.05))
        rows, cols = np.nonzero(red)
        width, height = np.ptp(cols), np.ptp(rows)
        assert width > 0.85 * size[0]  # framed tightly: span fills the width
        assert 2 < width / height < 8  # chord 1.2 m vs span 6 m, in perspective


def test_preset_fov():
    box = box_corners(-np.ones(3), np.ones(3))
    for view in VIEWS:
        assert math.isclose(camera_preset(view, box).fov, PRESET_FOV[view])
    assert math.isclose(camera_preset("iso", box, fov=math.radians(50)).fov, math.radians(50))
