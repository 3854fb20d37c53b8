"""Start-up: a first analysis that is done at once is shown in full; the panels read viser's
icons from one opened archive (the same SVG text)."""

from __future__ import annotations

import zipfile

from conftest import AIRCRAFT_DIR

from app.pipeline import run_pipeline
from app.server import StripsynthApp
from app.session import Session
from geometry.assembly import load_assembly


def test_a_first_analysis_done_at_once_is_shown_in_full():
    asm = load_assembly(AIRCRAFT_DIR / "3seg_twin.toml")
    full = run_pipeline(asm)
    calls = []

    def instant(a):  # the worker's first run returns at once
        calls.append(a)
        return full if a == asm else run_pipeline(a)

    s = Session(asm, compute=instant, recovery=False, start=False)
    app = StripsynthApp(s)
    try:
        assert app.wait_idle(120) and calls == [asm]
        assert app.pushes >= 1
        strips = app.server.scene.get_handle_by_name("/aircraft/strips")
        assert strips.points.shape == (2 * full.aero.strips.n, 2, 3)
        for mid in asm.ids:
            assert app.server.scene.get_handle_by_name(f"/aircraft/m/{mid}") is not None
        assert "✓ up to date" in app.panels.status.content
        assert "Rate-loop gains" in app.panels.gains.content
    finally:
        app.stop()


def test_shared_icon_archive_gives_viser_the_same_svg():
    import viser._gui_api as gui_api
    import viser._icons as icons

    from app.panels import _share_icon_zip

    _share_icon_zip()
    _share_icon_zip()  # idempotent
    assert getattr(gui_api.svg_from_icon, "_stripsynth_shared", False)
    with zipfile.ZipFile(icons.ICONS_DIR / "tabler-icons.zip") as z:
        for name in ("plus", "trash", "device-floppy"):
            assert gui_api.svg_from_icon(name) == z.read(f"{name}.svg").decode("utf-8")
