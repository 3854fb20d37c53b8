"""Strip forces shared by both 3D models, vectorised over N strips and a batch of B flight states.

A flight state is the aircraft's velocity relative to the air ``vel`` (B,3) [m/s], its body
rates ``omega`` (B,3) [rad/s] and the control inputs ``controls`` (B,K) [rad] in the order of
:attr:`SectionArrays.inputs`; all body axes (:mod:`geometry.conventions`).  The air velocity
seen by a point is ``V_rel = -(vel + omega x (r - r_cg))``.

Section model (per strip, linear in angle, 2D data from :class:`~aero.result.SectionData`)::

    cl  = cl_alpha (alpha - alpha_L0 + tau eta delta_f)     (the models supply alpha or Gamma)
    cd  = cd0 + cd1 cl + cd2 cl^2                            (profile drag, 0 when inviscid)
    cm  = cm0 + cm_delta eta delta_f + dcm_q                 (about the quarter chord)
    dcm_q = -cl_alpha/16 * eps,  eps = c * d(alpha)/ds       (pitch-rate camber, below)

``delta_f = sum_k gain_k controls_k`` (conventions' mixing), ``tau`` the thin-airfoil flap
effectiveness (1 for all-flying surfaces), ``eta`` the large-deflection factor.

Pitch-rate section moment (thin-airfoil theory): a rotation ``omega`` makes the normal
velocity vary linearly along the chord, ``alpha(x) = alpha_0 + eps x/c`` with
``eps = -c ((omega x chord_vec) . normal) / |V_perp|``.  In Glauert's variables
(``x = c (1 - cos t)/2``) this is a parabolic camber line with ``A0 = alpha_0 + eps/2``,
``A1 = eps/2``, ``A2 = 0``, so ``cl = pi (2 A0 + A1) = 2 pi alpha(3c/4)`` (the lift is that of
the 3/4-chord angle: the collocation point captures it) and ``cm_c/4 = pi/4 (A2 - A1) =
-pi eps/8``, scaled here by ``cl_alpha / 2 pi``.  Nose-up pitch on a wing gives ``eps > 0`` and
a nose-down section moment (pitch damping); ``tests/test_aero_core.py`` checks the sign.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aero.airfoil import flap_effectiveness, flap_moment_derivative, large_deflection_factor
from aero.result import SectionData
from geometry.strips import Strips


@dataclass(frozen=True, eq=False)
class SectionArrays:
    """Per-strip 2D section coefficients (N,) and the control gain matrix (K,N)."""

    cl0: np.ndarray
    cla: np.ndarray  # per rad
    cm0: np.ndarray
    cd0: np.ndarray
    cd1: np.ndarray
    cd2: np.ndarray
    tau: np.ndarray  # flap effectiveness d(alpha_eff)/d(delta_f); 1 all-flying, 0 no control
    cm_delta: np.ndarray  # d cm_c/4 / d delta_f per rad
    alpha_min: np.ndarray  # rad
    alpha_max: np.ndarray  # rad
    gains: np.ndarray  # (K,N) delta_f = controls @ gains
    inputs: tuple[str, ...]  # the K control inputs

    @property
    def alpha_l0(self) -> np.ndarray:
        return -self.cl0 / self.cla


def section_arrays(
    strips: Strips, sections: list[SectionData], inviscid: bool = False
) -> SectionArrays:
    """Gather per-strip section data into arrays; flap theory from the chord fraction.

    Parameters
    ----------
    strips : Strips
    sections : list of SectionData
        One per strip.
    inviscid : bool
        No profile drag.

    Returns
    -------
    SectionArrays
        (N,) arrays: cl0, lift slope [1/rad], cm0, drag polar, flap effectiveness and moment
        derivative [1/rad], valid alpha range [rad]; the (K, N) control gains.
    """

    # per unique section object, then gathered (sections repeat per surface): the ids of a
    # few hundred strips deduplicated by numpy, not a Python dict per strip
    ids = np.fromiter(map(id, sections), dtype=np.int64, count=len(sections))
    _, first, which = np.unique(ids, return_index=True, return_inverse=True)
    table = [sections[i] for i in first.tolist()]

    def col(attr):
        return np.array([getattr(s, attr) for s in table], dtype=float)[which]

    cf = np.asarray(strips.control_chord_fraction, dtype=float)
    has = cf > 0.0
    cfc = np.clip(cf, 0.0, 1.0)
    tau = np.where(has, flap_effectiveness(cfc), 0.0)
    cmd = np.where(has & (cfc < 1.0), flap_moment_derivative(cfc), 0.0)
    from geometry.conventions import CONTROL_INPUTS

    inputs = tuple(
        k for k in CONTROL_INPUTS if k in strips.control_gain and np.any(strips.control_gain[k])
    )
    gains = np.array([strips.control_gain[k] for k in inputs], dtype=float).reshape(
        len(inputs), strips.n
    )
    zero = np.zeros(strips.n)
    return SectionArrays(
        cl0=col("cl0"),
        cla=col("cl_alpha"),
        cm0=col("cm0"),
        cd0=zero if inviscid else col("cd0"),
        cd1=zero if inviscid else col("cd1"),
        cd2=zero if inviscid else col("cd2"),
        tau=tau,
        cm_delta=cmd,
        alpha_min=np.radians(col("alpha_min_deg")),
        alpha_max=np.radians(col("alpha_max_deg")),
        gains=gains,
        inputs=inputs,
    )


@dataclass(frozen=True)
class Loads:
    """Total aerodynamic force [N] and moment about the CG [N m], body axes, per state (B,3);
    with ``detail`` also per-strip arrays (B,N): ``cl``, ``alpha`` [rad], ``force`` (B,N,3) [N],
    ``lift_per_span`` [N/m]."""

    force: np.ndarray
    moment: np.ndarray
    cl: np.ndarray | None = None
    alpha: np.ndarray | None = None
    strip_force: np.ndarray | None = None
    lift_per_span: np.ndarray | None = None


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` over the last axis (length 3) with broadcasting; faster than ``np.cross``."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def point_velocity(
    points: np.ndarray, cg: np.ndarray, vel: np.ndarray, omega: np.ndarray
) -> np.ndarray:
    """``V_rel = -(vel + omega x (r - cg))`` at ``points`` (N,3) for each state: (B,N,3)."""
    rel = points - cg
    return -(vel[:, None, :] + cross(omega[:, None, :], rel[None, :, :]))


def in_plane(v: np.ndarray, span_vec: np.ndarray) -> np.ndarray:
    """``v`` (B,N,3) with its component along each strip's span removed."""
    return v - np.einsum("bnk,nk->bn", v, span_vec)[..., None] * span_vec


def flap_deflection(controls: np.ndarray, sec: SectionArrays) -> np.ndarray:
    """Strip flap deflections ``delta_f`` (B,N) [rad] from the inputs (B,K)."""
    if sec.gains.shape[0] == 0:
        return np.zeros((controls.shape[0], sec.cl0.shape[0]))
    return controls @ sec.gains


def pitch_rate_camber(strips: Strips, omega: np.ndarray, vperp_mag: np.ndarray) -> np.ndarray:
    """``eps = -c ((omega x chord_vec) . normal) / |V_perp|`` (B,N): the change of local angle of
    attack from leading to trailing edge caused by the rotation (see module docstring)."""
    oc = cross(omega[:, None, :], strips.chord_vec[None, :, :])
    return -strips.chord * np.einsum("bnk,nk->bn", oc, strips.normal) / vperp_mag


def profile_and_moment(
    strips: Strips,
    sec: SectionArrays,
    v_plane: np.ndarray,
    cl: np.ndarray,
    delta_eff: np.ndarray,
    dcm_q: np.ndarray,
    density: float,
    cm_delta: np.ndarray | None = None,
    extra_cd: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Profile drag force (B,N,3) along the in-plane local flow and section moment (B,N,3) about
    ``span_vec`` (``q_perp c^2 w cm``).  ``delta_eff`` = ``eta * delta_f`` [rad]."""
    vmag2 = np.einsum("bnk,bnk->bn", v_plane, v_plane)
    q = 0.5 * density * vmag2
    cd = sec.cd0 + sec.cd1 * cl + sec.cd2 * cl * cl
    if extra_cd is not None:
        cd = cd + extra_cd
    vmag = np.sqrt(vmag2)
    drag = (q * strips.area * cd / vmag)[..., None] * v_plane  # along the air's motion
    cmd = sec.cm_delta if cm_delta is None else cm_delta
    cm = sec.cm0 + cmd * delta_eff + dcm_q
    mom = (q * strips.area * strips.chord * cm)[..., None] * strips.span_vec
    return drag, mom


def effective_flap(delta_f: np.ndarray) -> np.ndarray:
    """``eta(delta_f) * delta_f``: the deflection after the large-deflection correction (``eta``
    is exactly 1 up to ``ETA_LINEAR_LIMIT_DEG``: no work for small deflections)."""
    from aero.airfoil import ETA_LINEAR_LIMIT_DEG

    if delta_f.size == 0 or np.abs(delta_f).max() <= np.radians(ETA_LINEAR_LIMIT_DEG):
        return delta_f
    return large_deflection_factor(delta_f) * delta_f
