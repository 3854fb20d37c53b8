"""Side-by-side comparison of our strip-theory analysis with AVL (``analyze --compare avl``).

``compare(aero, avl)`` lines up every derivative (ours, AVL, difference in % of AVL, or the
absolute difference where AVL's value is near zero), trim, static margin and — when synthesis
is available — the rate-loop gains and step metrics designed from both models.

The AVL linear model behind the AVL gains is :func:`aero.avl_linear.avl_linear_model`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

from aero.avl_linear import avl_linear_model
from aero.names import KEY_DERIVATIVES
from aero.result import DERIVATIVE_KEYS, AeroResult
from geometry.errors import StripsynthError

AXES_ = ("roll", "pitch", "yaw")

#: Below these |AVL| values a derivative is "near zero": the absolute difference is reported.
NEAR_ZERO = 0.02
GAIN_KEYS = ("P", "I", "FF")
#: An integral gain below this fraction of P * wn is compared absolutely (see _synth_rows).
I_FLOOR_FRACTION = 0.2


@dataclass(frozen=True)
class Row:
    """One compared quantity: ``diff_pct`` (% of |AVL|) or, near zero, ``diff_abs``."""

    key: str
    ours: float
    avl: float
    diff_pct: float | None
    diff_abs: float

    @property
    def sign_ok(self) -> bool:
        """Same sign (or both near zero)."""
        if abs(self.avl) < NEAR_ZERO and abs(self.ours) < NEAR_ZERO:
            return True
        return math.copysign(1.0, self.ours) == math.copysign(1.0, self.avl)

    def text(self) -> str:
        if self.diff_pct is None:
            return f"{self.diff_abs:+.4f} (abs)"
        return f"{self.diff_pct:+.1f} %"


def row(key: str, ours: float, avl: float, floor: float = NEAR_ZERO) -> Row:
    """One compared value.

    Parameters
    ----------
    key : str
        The derivative or trim key.
    ours, avl : float
        Both values, in the key's unit (per rad, deg, ...).
    floor : float
        Below this ``|avl|`` the % difference is left out (only the absolute one is reported).

    Returns
    -------
    Row
    """
    ours, avl = float(ours), float(avl)
    pct = None if abs(avl) < floor else 100.0 * (ours - avl) / abs(avl)
    return Row(key, ours, avl, pct, ours - avl)


@dataclass(frozen=True)
class Comparison:
    """Ours vs AVL for one aircraft (see the module docstring)."""

    name: str
    model: str  # our 3D model
    derivatives: tuple[Row, ...]
    trim: tuple[Row, ...]
    static_margin: Row
    gains: dict[str, tuple[Row, ...]] = field(default_factory=dict)  # axis -> P, I, FF rows
    step: dict[str, tuple[Row, ...]] = field(default_factory=dict)  # axis -> step metric rows
    avl_json: dict[str, Any] = field(default_factory=dict)  # the ``avl`` block
    notes: tuple[str, ...] = ()
    # axis -> {"targets_met", "notes"}: AVL's gains flown on our model (every axis; a missing
    # or failed one is a miss)
    cross: dict[str, dict[str, Any]] = field(default_factory=dict)

    def get(self, key: str) -> Row:
        """The derivative row of ``key`` (:class:`KeyError` if there is none).

        Parameters
        ----------
        key : str

        Returns
        -------
        Row
        """
        for r in self.derivatives:
            if r.key == key:
                return r
        raise KeyError(key)

    def worst(self, keys: tuple[str, ...] = KEY_DERIVATIVES) -> Row:
        """The key derivative with the largest |% difference|.

        Parameters
        ----------
        keys : tuple of str
            The derivatives to look at (default :data:`KEY_DERIVATIVES`).

        Returns
        -------
        Row
        """
        rows = [self.get(k) for k in keys if self.get(k).diff_pct is not None]
        return max(rows, key=lambda r: abs(r.diff_pct))

    @property
    def static_margin_pct(self) -> Row:
        """The static margin in % MAC (how people read it; ``static_margin`` is a fraction)."""
        r = self.static_margin
        return Row("static margin [% MAC]", 100 * r.ours, 100 * r.avl, r.diff_pct, 100 * r.diff_abs)

    def to_json(self) -> dict[str, Any]:
        def rj(r: Row) -> dict[str, Any]:
            return {"ours": r.ours, "avl": r.avl, "diff_pct": r.diff_pct, "diff_abs": r.diff_abs}

        return {
            "name": self.name,
            "model": self.model,
            "derivatives": {r.key: rj(r) for r in self.derivatives},
            "trim": {r.key: rj(r) for r in self.trim},
            "static_margin": rj(self.static_margin),  # fraction of c (kept for existing readers)
            "static_margin_pct_mac": rj(self.static_margin_pct),
            "gains": {a: {r.key: rj(r) for r in rows} for a, rows in self.gains.items()},
            "step": {a: {r.key: rj(r) for r in rows} for a, rows in self.step.items()},
            "avl": self.avl_json,
            "notes": list(self.notes),
        }

    def to_markdown(self, title: bool = True) -> str:
        """The comparison as markdown tables: derivatives, trim, gains and steps when designed.

        Parameters
        ----------
        title : bool
            Start with a ``###`` heading naming the aircraft and model.

        Returns
        -------
        str
        """
        out = [f"### {self.name} — `{self.model}` vs AVL", ""] if title else []

        # every "ours" here is the like-for-like run (inviscid 2D data, as AVL has): its trim
        # differs from the main (viscous) table, so the column says so beside the numbers
        def table(head: str, rows) -> list[str]:
            t = [f"| {head} | ours (inviscid) | AVL | difference |", "|---|---:|---:|---:|"]
            for r in rows:
                flag = "" if r.sign_ok else " **sign**"
                t.append(f"| {r.key} | {r.ours:.4g} | {r.avl:.4g} | {r.text()}{flag} |")
            return t + [""]

        out += table("derivative (per rad)", self.derivatives)
        out += table("trim (inviscid, like for like)", (*self.trim, self.static_margin_pct))
        if self.gains:
            rows = [
                Row(f"{a} {r.key}", r.ours, r.avl, r.diff_pct, r.diff_abs)
                for a, rs in self.gains.items()
                for r in rs
            ]
            out += table("gain (PX4 units)", rows)
        if self.step:
            rows = [
                Row(f"{a} {r.key}", r.ours, r.avl, r.diff_pct, r.diff_abs)
                for a, rs in self.step.items()
                for r in rs
            ]
            out += table("step (full model)", rows)
        out += [f"- {n}" for n in self.notes]
        return "\n".join(out).rstrip() + "\n"

    def dumps(self) -> str:
        return json.dumps(self.to_json(), indent=2)


# ---------------------------------------------------------------- comparison


def _synth_rows(ours_s, avl_s) -> tuple[dict, dict, list[str]]:
    gains, step, notes = {}, {}, []
    for axis in ("roll", "pitch", "yaw"):
        a, b = ours_s.axes.get(axis), avl_s.axes.get(axis)
        if a is None or b is None:
            why = ours_s.errors.get(axis) or avl_s.errors.get(axis)
            if why:
                notes.append(f"{axis}: not designed ({why})")
            continue
        # gains that are ~0 (e.g. roll P when the airframe damps itself) get an absolute diff;
        # so does an I that acts less than P does at the loop's bandwidth (I/wn < 0.2 P): it is
        # then ill-conditioned (e.g. yaw wn just above the bound where I -> 0) and irrelevant
        floors = {"P": 1e-3, "I": max(1e-3, I_FLOOR_FRACTION * b.P * b.wn), "FF": 1e-3}
        gains[axis] = tuple(row(k, getattr(a, k), getattr(b, k), floors[k]) for k in GAIN_KEYS) + (
            row("wn", a.wn, b.wn, 1e-9),
        )
        step[axis] = (
            row("rise_time", a.full.rise_time, b.full.rise_time, 1e-9),
            row("overshoot", a.full.overshoot, b.full.overshoot, 1.0),
            row(
                "peak_deflection_deg", a.full.peak_deflection_deg, b.full.peak_deflection_deg, 1e-9
            ),
        )
    return gains, step, notes


def compare(aero: AeroResult, avl, *, design: dict | None = None, synth: bool = True) -> Comparison:
    """Ours against AVL: derivatives, trim and, optionally, the gains designed from each.

    Parameters
    ----------
    aero : AeroResult
        Ours (like for like: the ``--inviscid`` analysis).
    avl : AvlResult
        :func:`aero.avl_run.run_avl` on the same aircraft.
    design : dict, optional
        The ``[design]`` table for the synthesis.
    synth : bool
        Also design the rate loops from both models (``synth.design``; skipped with a note when
        synthesis is unavailable or fails).

    Returns
    -------
    Comparison
    """
    # a derivative of an absent control is 0 on both sides (our result may omit the key)
    drows = tuple(
        row(k, aero.derivatives.get(k, 0.0), avl.derivatives.get(k, 0.0)) for k in DERIVATIVE_KEYS
    )
    trows = (
        row("alpha_deg", aero.trim.alpha_deg, avl.trim.alpha_deg, 0.5),
        row("CL", aero.trim.CL, avl.trim.CL, 1e-6),
        row("elevator_deg", aero.trim.elevator_deg, avl.trim.elevator_deg, 0.5),
        row("neutral_point_x", aero.neutral_point_x, avl.neutral_point_x, 0.05),
    )
    sm = row("static_margin", aero.static_margin, avl.static_margin, 0.02)
    gains, step, notes, cross = {}, {}, [], {}
    avl_json = avl.to_json()
    if synth:
        try:
            from synth.design import synthesize, synthesize_result

            ours_s = synthesize_result(aero, design)
            lin = avl_linear_model(aero, avl.derivatives)
            avl_s = synthesize(lin, dict(aero.max_deflection_deg), design, aero.airspeed)
            gains, step, notes = _synth_rows(ours_s, avl_s)
            sj = avl_s.to_json()
            avl_json.update(gains=sj["gains"], step=sj["step"], margins=sj["margins"])
            # AVL's gains flown on our model (nominal and every corner): the robust law's
            # optimum is flat, so two near-equal models may pick gains some % apart that fly
            # the same; what must hold is that either model's gains meet the other's targets
            given = {k: (a.kp_rad, a.ki_rad, a.ff_rad) for k, a in avl_s.axes.items()}
            flown = synthesize(
                aero.linear, dict(aero.max_deflection_deg), design, aero.airspeed, given=given
            )
            for axis in ("roll", "pitch", "yaw"):
                a = flown.axes.get(axis)
                cross[axis] = {
                    "targets_met": a is not None and a.targets_met,
                    "notes": list(a.target_notes)
                    if a is not None
                    else [flown.errors.get(axis, "not designed")],
                }
            avl_json["cross"] = cross
        except StripsynthError as e:  # the project's own errors; the derivatives still stand
            notes.append(f"gains not compared: {e}")
            cross = {axis: {"targets_met": False, "notes": [str(e)]} for axis in AXES_}
    name = getattr(aero.aircraft, "name", "") or "aircraft"
    return Comparison(
        name, aero.model, drows, trows, sm, gains, step, avl_json, tuple(notes), cross
    )


def compare_assembly(
    assembly,
    *,
    model: str = "coupled",
    design: dict | None = None,
    avl_kw: dict | None = None,
    synth: bool = True,
):
    """Analyse an assembly like for like with AVL and compare.

    Ours with ``--inviscid`` section data; AVL's CLAF from the same section lift slopes, the
    same trim CL and Cm = 0.

    Parameters
    ----------
    assembly : Assembly
    model : {"coupled", "classic"}
    design : dict, optional
        The ``[design]`` table (default the assembly's).
    avl_kw : dict, optional
        :func:`aero.avl_run.run_avl` keywords over ``VALIDATION_LATTICE``.
    synth : bool
        Also compare the gains.

    Returns
    -------
    (Comparison, AeroResult, AvlResult)
    """
    from aero.analysis import analyze
    from aero.avl_run import VALIDATION_LATTICE, run_avl

    aero = analyze(assembly, model=model, inviscid=True)
    kw = dict(VALIDATION_LATTICE)
    kw.update(avl_kw or {})
    avl = run_avl(
        aero.aircraft,
        airspeed=aero.airspeed,
        density=aero.density,
        mass=aero.mass,
        section_data=aero.airfoils,
        airfoil_dir=getattr(aero.aircraft, "base_dir", None),
        **kw,
    )
    if design is None:
        design = getattr(assembly, "design", None)
    return compare(aero, avl, design=design, synth=synth), aero, avl
