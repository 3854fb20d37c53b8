"""GUI panels of the configurator (server-level ``server.gui``: every tab sees the same).

Widgets are built once and updated by value; only the Properties panel is rebuilt, when the
selection (or the set of fields it shows) changes. Callbacks are thin: they call the controller
(:class:`app.server.StripsynthApp`), which calls the session. Labels are stable; the browser tests
click them (listed in ``docs/app.md``).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import viser
import viser.uplot as vu

from app.scene import legend_html

if TYPE_CHECKING:
    from app.session import SessionState
    from geometry.catalog import FieldSpec

#: Palette button label per catalog type (anything else: "Add <type>").
ADD_LABELS = {
    "wing_segment": "Add wing segment",
    "tail": "Add tail",
    "vtail": "Add V-tail",
    "pod": "Add pod",
}
#: Download buttons: label -> export kind of ``Session.export``.
DOWNLOADS = {
    "Download .toml": "toml",
    "Download .params": "params",
    "Download .parm": "parm",
    "Download .stl": "stl",
    "Download .glb": "glb",
    "Download .avl": "avl",
    "Download report": "report",
}
#: Camera buttons of the Status window: label -> ``app.screenshot`` view preset.
CAMERA_VIEWS = {"Fit": "iso", "Top": "top", "Side": "side", "Front": "front"}
#: The floating Status window (top left of the canvas): always in sight, whatever the panel
#: scrolls to. Its tab label is how screenshots find it (``app.screenshot``).
STATUS_TAB = "Status"
STATUS_WIDTH = 360.0  # px
AXES = ("roll", "pitch", "yaw")
PREVIEW_INPUTS = ("aileron", "elevator", "rudder")
NO_CONTROL = "none"
#: The one-line hint under the palette (drag and drop is not discoverable otherwise).
HINT = (
    "_Tip: click a module to select it; drag it onto a free port to attach it, or away from "
    "the aircraft to detach it._"
)


def _share_icon_zip() -> None:
    """Start-up cost: viser 1.1.1 opens its icon archive (1.9 MB, 5,000 entries) anew for every
    distinct icon (``viser._icons.svg_from_icon``), 30-130 ms each on a loaded 2-core machine,
    and the panels use 16: most of the GUI build. Read them from one archive opened once (the
    same SVG text; idempotent; viser's own function stays the fallback)."""
    import zipfile
    from functools import lru_cache

    import viser._gui_api as gui_api
    import viser._gui_handles as gui_handles
    import viser._icons as icons

    original = icons.svg_from_icon
    if getattr(original, "_stripsynth_shared", False):
        return
    lock = threading.Lock()
    archive: list[zipfile.ZipFile] = []

    @lru_cache(maxsize=256)
    def svg_from_icon(icon_name: str) -> str:
        try:
            with lock:
                if not archive:
                    archive.append(zipfile.ZipFile(icons.ICONS_DIR / "tabler-icons.zip"))
                return archive[0].read(f"{icon_name}.svg").decode("utf-8")
        except (OSError, KeyError, zipfile.BadZipFile):
            return original(icon_name)

    svg_from_icon._stripsynth_shared = True  # type: ignore[attr-defined]
    for mod in (icons, gui_api, gui_handles):
        if getattr(mod, "svg_from_icon", None) is original:
            mod.svg_from_icon = svg_from_icon


def field_label(path: str, spec: FieldSpec) -> str:
    """``"span [m]"``, ``"horizontal.chord [m]"``, ``"control.chord_fraction"``."""
    return f"{path} [{spec.unit}]" if spec.unit else path


def number_text(v: float) -> str:
    """A model number as the field shows it (6 significant digits, no float noise)."""
    return format(float(v), ".6g")


def known_airfoils() -> list[str]:
    from geometry.airfoils import available_airfoils

    return list(available_airfoils())


def _airfoils(current: str) -> list[str]:
    try:
        names = known_airfoils()
    except Exception:
        names = []
    return sorted({*names, current})


@dataclass
class _Field:
    path: str
    spec: FieldSpec
    handle: Any
    error: Any


@dataclass
class Panels:
    """Every panel; ``app`` is the controller (see module docstring)."""

    server: viser.ViserServer
    app: Any
    module_types: tuple[str, ...]
    fields: dict[str, _Field] = field(default_factory=dict)
    _shape: tuple | None = None  # what the Properties panel was built for
    _lock: threading.RLock = field(default_factory=threading.RLock)

    def __post_init__(self) -> None:
        _share_icon_zip()
        gui = self.server.gui
        gui.configure_theme(show_logo=False, show_share_button=False, control_width="large",
                            dark_mode=False)  # fmt: skip
        # the status line lives in its own floating window so it never scrolls out of sight
        self.status_panel = gui.add_panel()
        with self.status_panel.add_tab(STATUS_TAB, viser.Icon.INFO_CIRCLE):
            self.status = gui.add_markdown("**stripsynth** — starting…")
            self.camera_buttons = gui.add_button_group("Camera", options=tuple(CAMERA_VIEWS))
            self.camera_buttons.on_click(
                lambda e: self.app.frame(CAMERA_VIEWS[e.target.value], e.client)
            )
        self.status_panel.float(x=12, y=12, width=STATUS_WIDTH)
        # File starts collapsed so the results tabs sit high in the panel without scrolling
        with gui.add_folder("File", expand_by_default=False):
            self._file_panel(gui)
        with gui.add_folder("Modules"):
            self._palette(gui)
        with gui.add_folder("View", expand_by_default=False):
            self._view_panel(gui)
        tabs = gui.add_tab_group()
        self.tab_props = tabs.add_tab("Properties", viser.Icon.ADJUSTMENTS)
        with self.tab_props:
            self.props_head = gui.add_markdown("")
            self.props_box = gui.add_folder("Module", order=1000.0)
            with gui.add_folder("Flight", order=2000.0):
                self._flight_panel(gui)
        with tabs.add_tab("Derivatives", viser.Icon.TABLE):
            self.deriv = gui.add_markdown("_no analysis yet_")
            self.avl_button = gui.add_button("Verify with AVL", icon=viser.Icon.CHECKS)
            self.avl_button.on_click(lambda e: self.app.verify_avl(e.client))
            self.avl_status = gui.add_markdown("")
        with tabs.add_tab("Gains", viser.Icon.ADJUSTMENTS_ALT):
            self._gains_panel(gui)
        with tabs.add_tab("Steps", viser.Icon.CHART_LINE):
            self._steps_panel(gui)
        with tabs.add_tab("Flight", viser.Icon.PLANE):
            from app.flight_tab import FlightTab

            self.flight_tab = FlightTab(gui, self.app)

    # ---------------------------------------------------------------- building
    def _file_panel(self, gui) -> None:
        app = self.app
        row = [("New", viser.Icon.FILE), ("Save", viser.Icon.DEVICE_FLOPPY)]
        for label, icon in row:
            b = gui.add_button(label, icon=icon)
            b.on_click(lambda e, lab=label: app.file_action(lab, e.client))
        self.open_button = gui.add_upload_button("Open", icon=viser.Icon.FOLDER_OPEN,
                                                 mime_type=".toml,text/plain,*/*")  # fmt: skip
        self.open_button.on_upload(lambda e: app.open_upload(e.target.value, e.client))
        # a file name in the server's workspace (app.workspace), never a path
        self.save_path = gui.add_text("Save as name", initial_value="",
                                      hint="a file name, e.g. my_plane.toml")  # fmt: skip
        b = gui.add_button("Save as", icon=viser.Icon.DEVICE_FLOPPY)
        b.on_click(lambda e: app.file_action("Save as", e.client))
        self.undo_button = gui.add_button("Undo", icon=viser.Icon.ARROW_BACK_UP, disabled=True)
        self.undo_button.on_click(lambda e: app.undo())
        self.redo_button = gui.add_button("Redo", icon=viser.Icon.ARROW_FORWARD_UP,
                                          disabled=True)  # fmt: skip
        self.redo_button.on_click(lambda e: app.redo())
        self.download_buttons = {}
        with gui.add_folder("Downloads", expand_by_default=False):
            for label, kind in DOWNLOADS.items():
                b = gui.add_button(label, icon=viser.Icon.DOWNLOAD)
                b.on_click(lambda e, k=kind: app.download(k, e.client))
                self.download_buttons[kind] = b
            # why the autopilot-parameter downloads are disabled (synth.safety)
            self.download_gate = gui.add_markdown("", visible=False)
        self.file_msg = gui.add_markdown("")

    def _palette(self, gui) -> None:
        app = self.app
        self.add_buttons = {}
        types = [t for t in ADD_LABELS if t in self.module_types]
        types += [t for t in self.module_types if t not in ADD_LABELS]
        for t in types:
            b = gui.add_button(ADD_LABELS.get(t, f"Add {t}"), icon=viser.Icon.PLUS)
            b.on_click(lambda e, tt=t: app.add(tt, e.client))
            self.add_buttons[t] = b
        self.delete_button = gui.add_button("Delete", icon=viser.Icon.TRASH, color="red")
        self.delete_button.on_click(lambda e: app.delete(e.client))
        self.mirror_button = gui.add_button("Mirror", icon=viser.Icon.FLIP_VERTICAL)
        self.mirror_button.on_click(lambda e: app.mirror(e.client))
        self.mirror_edits = gui.add_checkbox("Edit mirrored pairs together", True)
        self.mirror_edits.on_update(lambda e: app.set_mirror_edits(e.target.value))
        self.selected = gui.add_dropdown("Selected module", options=("(none)",))
        self.selected.on_update(lambda e: app.select_from_gui(e.target.value))
        self.palette_msg = gui.add_markdown("")
        gui.add_markdown(HINT)

    def _view_panel(self, gui) -> None:
        self.preview = {}
        for name in PREVIEW_INPUTS:
            s = gui.add_slider(f"{name} preview [deg]", min=-30.0, max=30.0, step=1.0,
                               initial_value=0.0)  # fmt: skip
            s.on_update(lambda e: self.app.set_preview(self.preview_values()))
            self.preview[name] = s
        self.show_strips = gui.add_checkbox("Show strips", True)
        self.show_strips.on_update(lambda e: self.app.set_strips_visible(e.target.value))
        self.legend = gui.add_html(legend_html(0.0, 1.0, False))

    def preview_values(self) -> dict[str, float]:
        return {k: float(np.radians(s.value)) for k, s in self.preview.items()}

    def _flight_panel(self, gui) -> None:
        self.flight = {}
        for key, label in (("airspeed", "airspeed [m/s]"), ("altitude", "altitude [m]")):
            # text, not a number input: a number input sends nothing for "abc" (no message)
            h = gui.add_text(label, initial_value="")
            err = gui.add_markdown("", visible=False)
            h.on_update(lambda e, k=key: self._flight_edit(k, e.target.value))
            self.flight[key] = (h, err)

    def _flight_edit(self, key: str, value: Any) -> None:
        if getattr(self._updating, "on", False):
            return
        h, md = self.flight[key]
        try:
            number = float(str(value).strip())
        except ValueError:
            err = f"{key}: must be a number, got '{value}'"
        else:
            err = self.app.set_flight(key, number)
        self._show_error(md, err)
        if err:  # the field shows what the model uses, the message what was refused
            asm = self.app.session.assembly
            self._put(h, number_text(asm.airspeed if key == "airspeed" else asm.altitude))

    def _put(self, handle: Any, value: Any) -> None:
        """Set a field from Python without it counting as a user edit."""
        was = getattr(self._updating, "on", False)
        self._updating.on = True
        try:
            handle.value = value
        finally:
            self._updating.on = was

    def _gains_panel(self, gui) -> None:
        from geometry.assembly import DESIGN_LAWS

        self.law = gui.add_dropdown("design law", options=DESIGN_LAWS)
        self.law_error = gui.add_markdown("", visible=False)
        self.law.on_update(lambda e: self._law_edit())
        self.design = {}
        for axis in AXES:
            with gui.add_folder(f"{axis} loop", expand_by_default=False):
                mode = gui.add_dropdown(f"{axis} crossover cap", options=("auto", "fixed"))
                wn = gui.add_number(f"{axis} max crossover [rad/s]", initial_value=10.0, step=0.5)
                err = gui.add_markdown("", visible=False)
                mode.on_update(lambda e, a=axis: self._design_edit(a, "mode"))
                wn.on_update(lambda e, a=axis: self._design_edit(a, "wn"))
                self.design[axis] = {"mode": mode, "wn": wn, "error": err}
        self.gains = gui.add_markdown("_no gains yet_")

    def _law_edit(self) -> None:
        if getattr(self._updating, "on", False):
            return
        self._show_error(self.law_error, self.app.set_design("law", self.law.value))

    def _design_edit(self, axis: str, what: str) -> None:
        if getattr(self._updating, "on", False):
            return
        d = self.design[axis]
        if d["mode"].value == "auto":
            err = self.app.set_design(f"{axis}.wn", "auto")
        else:
            err = self.app.set_design(f"{axis}.wn", d["wn"].value)
        self._show_error(d["error"], err)

    def _steps_panel(self, gui) -> None:
        self.steps = {}
        empty = (np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2))
        x = {"x": vu.Scale(time=False)}
        for axis in AXES:
            with gui.add_folder(f"{axis} step"):
                rate = gui.add_uplot(
                    empty + (np.zeros(2), np.zeros(2)),
                    (vu.Series(label="t [s]"),
                     vu.Series(label="command [deg/s]", stroke="#888", dash=(6, 4), width=1.5),
                     vu.Series(label="rate [deg/s]", stroke="#1f77b4", width=2),
                     vu.Series(label="rate, reduced [deg/s]", stroke="#2ca02c", width=1.2),
                     vu.Series(label="worst corner A", stroke="rgba(31,119,180,0.3)", width=1),
                     vu.Series(label="worst corner B", stroke="rgba(31,119,180,0.3)", width=1)),
                    scales=x, title=f"{axis} rate", aspect=1.8,
                )  # fmt: skip
                defl = gui.add_uplot(
                    empty,
                    (vu.Series(label="t [s]"),
                     vu.Series(label="deflection [deg]", stroke="#ff7f0e", width=2),
                     vu.Series(label="+limit [deg]", stroke="#d62728", dash=(4, 4), width=1),
                     vu.Series(label="-limit [deg]", stroke="#d62728", dash=(4, 4), width=1)),
                    scales=x, title=f"{axis} deflection", aspect=1.8,
                )  # fmt: skip
                note = gui.add_markdown("")
                self.steps[axis] = (rate, defl, note)

    _updating = threading.local()  # set while values are pushed from Python (not user edits)

    # ---------------------------------------------------------------- properties
    def _show_error(self, md: Any, err: str | None) -> None:
        md.content = f"<span style='color:#c00'>⚠ {err}</span>" if err else ""
        md.visible = bool(err)

    def _shape_of(self, state: SessionState) -> tuple | None:
        sel = state.selection
        if sel is None or sel not in state.assembly.ids:
            return None
        m = state.assembly.module(sel)
        has_ctrl = "control" in m.params and m.params["control"] is not None
        return (sel, m.type, has_ctrl)

    def show_properties(self, state: SessionState) -> None:
        """(Re)build or refresh the Properties panel for the selection."""
        with self._lock:
            shape = self._shape_of(state)
            if shape != self._shape:
                self._build_properties(state, shape)
            self._refresh_properties(state)

    def _build_properties(self, state: SessionState, shape: tuple | None) -> None:
        from geometry.catalog import module_type

        gui = self.server.gui
        self.props_box.remove()
        self.fields = {}
        self._shape = shape
        with self.tab_props:
            self.props_box = gui.add_folder("Module", order=1000.0)
        if shape is None:
            self.props_head.content = "_Select a module (click it, or pick it in Modules)._"
            return
        mid, tname, has_ctrl = shape
        mt = module_type(tname)
        with self.props_box:
            self._build_fields(gui, mid, mt.fields, "", has_ctrl)

    def _build_fields(self, gui, mid: str, specs: dict, prefix: str, has_ctrl: bool) -> None:
        for name, spec in specs.items():
            path = prefix + name
            if spec.type == "table":
                if spec.optional:
                    choices = spec.fields["type"].choices if "type" in spec.fields else ()
                    h = gui.add_dropdown(f"{path}.type", options=(NO_CONTROL, *choices))
                    self._add_field(gui, mid, f"{path}.type", spec.fields.get("type"), h,
                                    optional_table=path)  # fmt: skip
                    if has_ctrl:
                        sub = {k: v for k, v in spec.fields.items() if k != "type"}
                        self._build_fields(gui, mid, sub, path + ".", has_ctrl)
                else:
                    self._build_fields(gui, mid, spec.fields, path + ".", has_ctrl)
                continue
            label = field_label(path, spec)
            if spec.type == "float":  # text: "abc" must reach us to be refused with a message
                h = gui.add_text(label, initial_value=number_text(spec.default or 0.0))
            elif spec.type == "choice":
                h = gui.add_dropdown(label, options=spec.choices or ("",))
            elif spec.type == "airfoil":
                h = gui.add_dropdown(label, options=_airfoils(str(spec.default)))
            else:
                h = gui.add_text(label, initial_value=str(spec.default or ""))
            self._add_field(gui, mid, path, spec, h)

    def _add_field(self, gui, mid: str, path: str, spec, handle, optional_table=None) -> None:
        err = gui.add_markdown("", visible=False)
        f = _Field(path, spec, handle, err)
        self.fields[path] = f

        def changed(e, f=f) -> None:
            if getattr(self._updating, "on", False):
                return
            v = e.target.value
            if optional_table is not None:  # the optional table's type: "none" removes it
                msg = self.app.set_field(mid, optional_table if v == NO_CONTROL else path,
                                         None if v == NO_CONTROL else v)  # fmt: skip
            else:
                msg = self.app.set_field(mid, path, v)
            self._show_error(f.error, msg)
            if msg:  # refused: the field goes back to the value the model uses
                self._refresh_field(f, self.app.session.state())

        handle.on_update(changed)

    def _refresh_properties(self, state: SessionState) -> None:
        if self._shape is None:
            return
        from geometry.catalog import resolve_params

        mid = self._shape[0]
        m = state.assembly.module(mid)
        params = resolve_params(m.type, m.params)
        where = (
            f"attached to `{m.attach}`"
            if m.attach
            else ("**root**" if m is state.assembly.modules[0] else "**unattached** (not analysed)")
        )
        partner = self.app.session.partner(mid)
        pair = f" · mirrored with `{partner}`" if partner else ""
        self.props_head.content = f"**{mid}** ({m.type}) — {where}{pair}"
        for f in self.fields.values():
            self._refresh_field(f, state, params)

    def _refresh_field(self, f: _Field, state: SessionState, params: dict | None = None) -> None:
        """Show the model's value of one Properties field (its error message stays)."""
        from geometry.catalog import resolve_params

        if params is None:
            if self._shape is None or self._shape[0] not in state.assembly.ids:
                return
            m = state.assembly.module(self._shape[0])
            params = resolve_params(m.type, m.params)
        v: Any = params
        for part in f.path.split("."):
            v = v.get(part) if isinstance(v, dict) else None
        if f.path.endswith(".type") and f.spec is not None and v is None:
            v = NO_CONTROL
        if v is None:
            return
        if f.spec is not None and f.spec.type == "airfoil":
            opts = _airfoils(str(v))
            if tuple(opts) != tuple(f.handle.options):
                f.handle.options = opts
        if f.spec is not None and f.spec.type == "float" and isinstance(v, int | float):
            v = number_text(v)
        try:
            self._put(f.handle, v)
        except Exception:
            pass

    # ---------------------------------------------------------------- per-state rendering
    def render(self, state: SessionState) -> None:
        """Everything but the 3D scene, from one state (called inside ``server.atomic()``)."""
        with self._lock:
            self.render_file_state(state)
            self.show_properties(state)
            self._render_flight(state)
            self._render_results(state)

    def render_file_state(self, state: SessionState) -> None:
        self.undo_button.disabled = not state.can_undo
        self.redo_button.disabled = not state.can_redo
        ids = ("(none)", *state.assembly.ids)
        if tuple(self.selected.options) != ids:
            self.selected.options = ids
        self._updating.on = True
        try:
            self.selected.value = state.selection or "(none)"
        finally:
            self._updating.on = False
        self.status.content = status_text(state)

    def _render_flight(self, state: SessionState) -> None:
        asm = state.assembly
        self._updating.on = True
        try:
            vals = {"airspeed": asm.airspeed, "altitude": asm.altitude}
            for k, (h, _err) in self.flight.items():
                h.value = number_text(vals[k])
            design = asm.design_params
            synth = state.valid.synth if state.valid is not None else None
            if not self.law_error.visible:
                self.law.value = design.get("law", "robust")
            for axis, d in self.design.items():
                if d["error"].visible:
                    continue
                wn = design[axis]["wn"]
                d["mode"].value = "auto" if wn == "auto" else "fixed"
                if wn != "auto":
                    d["wn"].value = float(wn)
                elif synth is not None and axis in synth.axes:
                    d["wn"].value = round(float(synth.axes[axis].gain_crossover), 3)
        finally:
            self._updating.on = False

    def _render_results(self, state: SessionState) -> None:

        if state.synth_pending:  # the current aerodynamics; its gains are being designed
            self._render_pending(state)
            return
        shown = state.valid or state.result
        aero = shown.aero if shown is not None else None
        synth = shown.synth if shown is not None else None
        stale = "\n\n_⚠ stale: showing the last valid analysis._" if state.stale else ""
        if aero is not None:
            self._render_derivatives(shown, stale)
        else:
            self.deriv.content = "_no analysis_" + _errors_md(state)
        self._render_gains(state, shown, synth, stale)

    def _render_derivatives(self, shown, stale: str) -> None:
        from app import summary

        aero = shown.aero
        ref = self.app.avl_reference(shown)
        self.deriv.content = (
            "#### Trim and stability\n" + summary.aircraft_text(aero, markdown=True)
            + "\n\n#### Derivatives (stability axes)\n"
            + summary.derivatives_text(aero, markdown=True, reference=ref)
            + "\n\n#### Modes\n" + summary.modes_text(aero, markdown=True) + stale
        )  # fmt: skip

    def _render_pending(self, state: SessionState) -> None:
        """Progressive push, phase 2: the current derivatives and modes; the Gains tab says
        "updating…" (never an older geometry's gains as current); the parameter downloads
        wait for the gains and the gate."""
        self._render_derivatives(state.result, "")
        self.gains.content = UPDATING
        self._render_gate(None, stale=False, pending=True)
        for _rate, _defl, note in self.steps.values():
            note.content = UPDATING + " (the plots still show the previous design)"
        lo, hi = self.app.scene.cl_range
        self.legend.content = legend_html(lo, hi, False)

    def _render_gains(self, state: SessionState, shown, synth, stale: str) -> None:
        from app import summary

        verdict = shown.safety if shown is not None else None
        if synth is not None:
            warn = [f"- {w}" for w in synth.warnings]  # every axis' warnings, once each
            warn += [f"- {w}" for w in (verdict.warnings if verdict is not None else ())]
            gate = ""
            if verdict is not None and not verdict.safe:
                gate = "\n\n**Export refused**\n" + "\n".join(f"- {r}" for r in verdict.reasons)
            self.gains.content = (
                f"#### Rate-loop gains (law {synth.law})\n"
                + summary.gains_text(synth, markdown=True) + gate
                + ("\n\n**Warnings**\n" + "\n".join(warn) if warn else "") + stale
            )  # fmt: skip
        else:
            self.gains.content = "_no gains_" + _errors_md(state)
        self._render_gate(verdict, stale=bool(state.stale))
        self._render_steps(synth)
        lo, hi = self.app.scene.cl_range
        self.legend.content = legend_html(lo, hi, state.stale)

    def _render_gate(self, verdict, stale: bool, pending: bool = False) -> None:
        """Autopilot-parameter downloads only for a design the safety gate passes."""
        refused = verdict is None or not verdict.safe or stale
        for kind in ("params", "parm"):
            if kind in self.download_buttons:
                self.download_buttons[kind].disabled = refused
        if verdict is not None and not verdict.safe:
            lines = "\n".join(f"- {r}" for r in verdict.reasons)
            self.download_gate.content = f"**.params / .parm refused**\n{lines}"
        elif pending:
            self.download_gate.content = "_.params / .parm: gains updating…_"
        elif stale:
            self.download_gate.content = "_.params / .parm: the current assembly failed_"
        else:
            self.download_gate.content = ""
        self.download_gate.visible = bool(self.download_gate.content)

    def _render_steps(self, synth) -> None:
        for axis, (rate, defl, note) in self.steps.items():
            a = synth.axes.get(axis) if synth is not None else None
            if a is None:
                why = synth.errors.get(axis, "not designed") if synth is not None else "no gains"
                note.content = f"_{axis}: {why}_"
                z = np.zeros(2)
                rate.data, defl.data = (z, z, z, z, z, z), (z, z, z, z)
                continue
            f, r = a.full, a.reduced
            t = np.asarray(f.t, float)
            red = np.interp(t, np.asarray(r.t, float), np.degrees(np.asarray(r.rate, float)))
            env = [np.interp(t, e["t"], np.degrees(e["rate"]))
                   for e in a.robust.get("envelope", [])]  # fmt: skip
            env = (env + [np.full_like(t, np.nan)] * 2)[:2]
            rate.data = (t, np.degrees(f.rate_cmd), np.degrees(f.rate), red, *env)
            lim = np.full_like(t, a.max_deflection_deg)
            defl.data = (t, np.degrees(f.deflection), lim, -lim)
            rb, d = a.robust, a.disturbance
            note.content = (
                f"rise {f.rise_time:.3f} s · overshoot {f.overshoot:.1f} % · settling (5 %) "
                f"{f.settling_time:.2f} s · peak {f.peak_deflection_deg:.1f}° of "
                f"±{a.max_deflection_deg:.0f}°  \nworst of {rb.get('corners', 0)} corners "
                f"(faint): overshoot {rb.get('worst_overshoot', float('nan')):.0f} %, PM "
                f"{rb.get('worst_pm_deg', float('nan')):.0f}° · 10 % moment step: peak "
                f"{d.get('peak_rate_deg_s', float('nan')):.1f}°/s, back in "
                f"{d.get('recovery_s', float('nan')):.2f} s"
            )


def _errors_md(state: SessionState) -> str:
    r = state.result
    if r is None or not r.errors:
        return ""
    return "\n\n" + "\n".join(f"- ⚠ {e}" for e in r.errors)


def status_text(state: SessionState) -> str:
    """The status line at the top: file, dirty flag, analysis state, errors."""
    name = state.path.name if state.path else "untitled"
    dirty = " •" if state.dirty else ""
    head = f"**{state.assembly.name}** — `{name}`{dirty}"
    r = state.result
    if r is None or not state.current:
        line = "computing…" + (f" ({state.stage})" if state.stage else "")
    elif state.synth_pending:
        t = sum(r.timings.values()) * 1000 if r.timings else 0.0
        line = f"✓ aerodynamics up to date ({t:.0f} ms) · gains updating…"
    elif state.stale:
        line = "⚠ **stale**: the current assembly failed; showing the last valid analysis"
    elif r.errors:
        line = "⚠ analysis incomplete"
    else:
        t = sum(r.timings.values()) * 1000 if r.timings else 0.0
        line = f"✓ up to date ({t:.0f} ms)"
    if r is not None and r.aero is not None and state.current:
        y = float(np.asarray(r.aero.mass.cg, float)[1])
        if abs(y) > 1e-3:  # ASYMMETRY_TOL of app.server
            line += f"\n\n⚠ **asymmetric**: CG y = {y:+.3f} m (the aircraft rolls at trim)"
    if state.synth_pending and state.stage:  # a long synthesis says so
        line += f" ({state.stage})"
    errs = "".join(f"\n- ⚠ {e}" for e in (r.errors if r is not None else ()))
    return f"{head}\n\n{line}{errs}"


Callback = Callable[..., Any]
#: What the Gains tab says while the current geometry's gains are being designed.
UPDATING = "_updating… (designing the gains of the current geometry)_"
