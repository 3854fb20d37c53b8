"""Both lateral rate loops closed together on the full lateral model: the coordinated turn.

PX4's fixed-wing yaw-rate loop is not flown on its own.  ``fw_att_control`` computes the yaw-rate
set-point from turn coordination, ``psi_dot_sp = g / V tan(phi) cos(theta)``, converted to the
body rate ``r_sp = cos(phi) cos(theta) psi_dot_sp`` (ECL ``YawController``), while the roll loop
makes the bank.  The yaw-rate loop is therefore a Dutch-roll damper plus a turn coordinator, and
this module checks it in that use:

* the lateral model ``(v, p, r, phi)`` with the aileron and the rudder each behind its own
  sample delay and servo (:func:`synth.plants.with_actuator`'s blocks), both in the torque
  convention;
* the roll loop (PI + FF on ``p``) and the yaw loop (PI + FF on ``r``) closed at once, the yaw
  set-point ``r_cmd = k_turn * phi + r_ext`` with ``k_turn = g / V`` (PX4's law linearised at
  small bank and pitch: ``cos^2(theta0)`` differs from 1 by < 0.3 % on the reference aircraft);
* the **turn-entry scenario**: a roll-rate command of the roll reference step ``P0`` held for
  ``T = phi_turn / P0``, which banks to ``phi_turn = V r_turn / g``, the bank whose coordinated
  turn rate is the yaw reference step ``r_turn`` (``[design] yaw.step_deg_s``, 20 deg/s: 30.6 deg
  of bank at 15 m/s).  It is a superposition of two steps, so the closed-form step response of
  :func:`synth.response.step_outputs` gives it exactly.

Everything is linear, so ``r_cmd`` uses ``phi`` itself (no ``tan``); the result scales with the
step sizes.  After the pulse the roll loop holds ``p = 0`` (its integrator holds the bank); the
slow residue ``phi' = tan(theta0) r`` is the attitude loop's to trim.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from geometry.conventions import G0
from synth import plants as _plants
from synth import response as _resp
from synth.gains import RateGains

#: Outputs of :func:`close_lateral`, in order.
OUTPUTS: tuple[str, ...] = (
    "r", "rudder", "rudder_cmd", "p", "phi", "aileron", "aileron_cmd", "beta", "r_cmd",
)  # fmt: skip


@dataclass(frozen=True)
class LateralDrive:
    """The lateral model behind two (delay, servo) drives; inputs the commanded torque-convention
    aileron and rudder [rad]."""

    A: np.ndarray  # states: lat (v, p, r, phi), aileron drive, rudder drive
    B: np.ndarray  # (n, 2)
    C_surf: np.ndarray  # (2, n): surface deflections (torque convention)
    D_surf: np.ndarray  # (2, 2)
    airspeed: float  # m/s
    theta0: float  # rad, trim pitch attitude
    signs: tuple[float, float]  # (aileron, rudder): input = sign * torque deflection
    open_lat: np.ndarray  # the bare airframe's lateral A (for the open-loop Dutch roll)

    @property
    def turn_gains(self) -> tuple[float, float]:
        """``(k_r, k_p)``: PX4's turn coordination linearised at ``theta0``, ``r_sp = k_r phi``
        and the body roll-rate set-point term ``k_p phi`` [1/s] (module docstring)."""
        w = G0 / self.airspeed
        c, s = math.cos(self.theta0), math.sin(self.theta0)
        return w * c * c, -w * s * c


def _lateral_matrices(linear) -> tuple[np.ndarray, np.ndarray, tuple[float, float]]:
    """The lateral ``A`` and the torque-convention ``[aileron, rudder]`` columns of ``B``."""
    _, sa = _plants.full_matrices(linear, "roll")
    _, sr = _plants.full_matrices(linear, "yaw")
    inputs = tuple(linear.lat_inputs)
    Bl = np.asarray(linear.lat.B, float)
    Bp = np.column_stack([sa * Bl[:, inputs.index("aileron")], sr * Bl[:, inputs.index("rudder")]])
    return np.asarray(linear.lat.A, float), Bp, (sa, sr)


def decoupled(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The *reduced* lateral model: the two plants the loops are designed on (roll mode ``L_p``,
    ``L_da``; Dutch roll in ``(v, r)`` with ``N_dr``, ``Y_dr``) coupled only through the bank
    (``phi' = p + tan(theta0) r`` and gravity ``g cos(theta0) phi`` in the side force).  The
    cross derivatives ``Y_p, L_v, L_r, N_p`` and ``N_da, Y_da, L_dr`` are dropped."""
    A, B = A.copy(), B.copy()
    A[0, 1] = A[1, 0] = A[1, 2] = A[2, 1] = 0.0
    B[0, 0] = B[2, 0] = B[1, 1] = 0.0
    return A, B


def lateral_drive(linear, tau: float, sample_time: float, reduced: bool = False) -> LateralDrive:
    """:class:`LateralDrive` of ``linear`` (needs both an aileron and a rudder); ``reduced``:
    on the :func:`decoupled` model."""
    Ap, Bp, signs = _lateral_matrices(linear)
    if reduced:
        Ap, Bp = decoupled(Ap, Bp)
    Ad, Bd, Cd, Dd = _plants.drive_matrices(tau, sample_time)
    n, m = Ap.shape[0], Ad.shape[0]
    N = n + 2 * m
    A = np.zeros((N, N))
    B = np.zeros((N, 2))
    Cs = np.zeros((2, N))
    Ds = np.zeros((2, 2))
    A[:n, :n] = Ap
    for j in range(2):
        s = slice(n + j * m, n + (j + 1) * m)
        A[s, s] = Ad
        B[s, j] = Bd[:, 0]
        Cs[j, s] = Cd[0]
        Ds[j, j] = Dd[0, 0]
        A[:n, s] += np.outer(Bp[:, j], Cd[0])
        B[:n, j] += Bp[:, j] * Dd[0, 0]
    return LateralDrive(
        A, B, Cs, Ds, float(linear.airspeed), float(linear.theta0), signs,
        np.asarray(linear.lat.A, float),
    )  # fmt: skip


def close_lateral(
    drive: LateralDrive,
    roll: RateGains | None,
    yaw: RateGains | None,
    coordinated: bool = True,
) -> _resp.ClosedLoop:
    """Roll and yaw PI + FF loops closed on ``drive`` (None: that loop open, surface at trim).

    Inputs ``[p_cmd, r_ext]`` [rad/s].  ``coordinated``: PX4's turn coordination, yaw set-point
    ``k_r phi + r_ext`` and roll set-point ``p_cmd + k_p phi`` (:attr:`LateralDrive.turn_gains`);
    otherwise ``r_ext`` and ``p_cmd`` alone.  Outputs :data:`OUTPUTS` (rad, rad/s, surfaces in
    the torque convention).  States: the drive's, then the roll and yaw integrators.
    """
    k_turn, k_p = drive.turn_gains if coordinated else (0.0, 0.0)
    n = drive.A.shape[0]
    N = n + 2
    zero = RateGains(1.0, 1.0, 0.0, 0.0, 0.0)
    ga, gr = roll or zero, yaw or zero
    # rate rows of the states: p = x[1], r = x[2], phi = x[3]
    cp, cr, cphi = (np.eye(N)[i] for i in (1, 2, 3))
    cxa, cxr = np.eye(N)[n], np.eye(N)[n + 1]
    # set-points from the states: r_cmd = k_turn phi + r_ext, p_sp = k_p phi + p_cmd
    c_rcmd, c_psp = k_turn * cphi, k_p * cphi
    # commanded deflections u = K X + L ref
    K = np.vstack(
        [
            (ga.ff + ga.kp) * c_psp - ga.kp * cp + ga.ki * cxa,
            (gr.ff + gr.kp) * c_rcmd - gr.kp * cr + gr.ki * cxr,
        ]
    )
    L = np.array([[ga.ff + ga.kp, 0.0], [0.0, gr.ff + gr.kp]])
    A = np.zeros((N, N))
    A[:n, :n] = drive.A
    A[n] = c_psp - cp  # roll integrator: p_sp - p
    A[n + 1] = c_rcmd - cr  # yaw integrator: r_cmd - r
    Bu = np.zeros((N, 2))
    Bu[:n] = drive.B
    A += Bu @ K
    B = Bu @ L
    B[n, 0] += 1.0
    B[n + 1, 1] += 1.0
    Cs = np.hstack([drive.C_surf, np.zeros((2, 2))])
    surf_C = Cs + drive.D_surf @ K
    surf_D = drive.D_surf @ L
    V = drive.airspeed
    rows_C = [cr, surf_C[1], K[1], cp, cphi, surf_C[0], K[0], np.eye(N)[0] / V, c_rcmd]
    rows_D = [np.zeros(2), surf_D[1], L[1], np.zeros(2), np.zeros(2), surf_D[0], L[0],
              np.zeros(2), np.array([0.0, 1.0])]  # fmt: skip
    return _resp.ClosedLoop(A, B, np.vstack(rows_C), np.vstack(rows_D))


def close_lateral_batch(
    drive: LateralDrive, roll: RateGains | None, yaws: list[RateGains], coordinated: bool = True
) -> _resp.ClosedLoop:
    """:func:`close_lateral` for each of the yaw gains ``yaws`` at once (the roll gains fixed):
    a :class:`synth.response.ClosedLoop` with a leading axis of ``len(yaws)``."""
    k_turn, k_p = drive.turn_gains if coordinated else (0.0, 0.0)
    n = drive.A.shape[0]
    N, M = n + 2, len(yaws)
    ga = roll or RateGains(1.0, 1.0, 0.0, 0.0, 0.0)
    kp, ki, ff = (np.array([getattr(g, k) for g in yaws], float) for k in ("kp", "ki", "ff"))
    cp, cr, cphi = (np.eye(N)[i] for i in (1, 2, 3))
    cxa, cxr = np.eye(N)[n], np.eye(N)[n + 1]
    c_rcmd, c_psp = k_turn * cphi, k_p * cphi
    K = np.empty((M, 2, N))
    K[:, 0] = (ga.ff + ga.kp) * c_psp - ga.kp * cp + ga.ki * cxa
    K[:, 1] = (ff + kp)[:, None] * c_rcmd - kp[:, None] * cr + ki[:, None] * cxr
    L = np.zeros((M, 2, 2))
    L[:, 0, 0], L[:, 1, 1] = ga.ff + ga.kp, ff + kp
    A0 = np.zeros((N, N))
    A0[:n, :n] = drive.A
    A0[n] = c_psp - cp
    A0[n + 1] = c_rcmd - cr
    Bu = np.zeros((N, 2))
    Bu[:n] = drive.B
    A = A0 + Bu @ K
    B = Bu @ L
    B[:, n, 0] += 1.0
    B[:, n + 1, 1] += 1.0
    Cs = np.hstack([drive.C_surf, np.zeros((2, 2))])
    surf_C = Cs + drive.D_surf @ K
    surf_D = drive.D_surf @ L
    V = drive.airspeed
    fixed = lambda row: np.broadcast_to(row, (M, N))  # noqa: E731
    C = np.stack(
        [fixed(cr), surf_C[:, 1], K[:, 1], fixed(cp), fixed(cphi), surf_C[:, 0], K[:, 0],
         fixed(np.eye(N)[0] / V), fixed(c_rcmd)], axis=1,
    )  # fmt: skip
    z = np.zeros((M, 2))
    D = np.stack(
        [z, surf_D[:, 1], L[:, 1], z, z, surf_D[:, 0], L[:, 0], z, z + np.array([0.0, 1.0])],
        axis=1,
    )
    return _resp.ClosedLoop(A, B, C, D)


def _column(cl: _resp.ClosedLoop, j: int) -> _resp.ClosedLoop:
    return _resp.ClosedLoop(cl.A, cl.B[:, j : j + 1], cl.C, cl.D[:, j : j + 1])


def turn_entry(
    cl: _resp.ClosedLoop, roll_rate: float, bank: float, t: np.ndarray
) -> dict[str, np.ndarray]:
    """The turn-entry scenario on a :func:`close_lateral` loop: ``p_cmd = roll_rate`` [rad/s]
    for ``bank / roll_rate`` s, then 0.  Returns each of :data:`OUTPUTS` over ``t`` (a uniform
    grid from 0: :func:`turn_entry_rows_batch`; else :func:`turn_entry_rows`)."""
    if _resp.is_uniform_grid(t):
        y = turn_entry_rows_batch(_resp.stacked(cl), roll_rate, bank, t[None])[0]
    else:
        y = turn_entry_rows(cl, roll_rate, bank, t)
    return dict(zip(OUTPUTS, y, strict=True))


def turn_entry_rows(
    cl: _resp.ClosedLoop,
    roll_rate: float,
    bank: float,
    t: np.ndarray,
    rows: slice | None = None,
    eig=None,
) -> np.ndarray:
    """:func:`turn_entry` as an array of the output ``rows`` (default all), one
    eigen-decomposition (``eig``, if given) for both steps of the pulse."""
    T = bank / roll_rate
    late = t > T
    tt = np.concatenate([t, t[late] - T])
    y = _resp.step_outputs(_column(cl, 0), tt, rows, eig)
    out = y[:, : t.size].copy()
    out[:, late] -= y[:, t.size :]
    return out * roll_rate


def turn_entry_rows_batch(
    cl: _resp.ClosedLoop,
    roll_rate: float,
    bank: float,
    t: np.ndarray,
    rows: slice | None = None,
    eig=None,
) -> np.ndarray:
    """:func:`turn_entry_rows` of a stack of loops (:func:`close_lateral_batch`), each on its
    own uniform time grid from 0 (``t``: ``np.linspace(0, t_end, n_t, axis=-1)``): shape ``(K,
    n_rows, n_t)``.

    After the pulse (``t > T``) the modal states decay freely from their values at ``T``:
    ``exp(lam (t - T)) (exp(lam T) - 1) / lam`` per unit step, the same as the difference of
    the two steps of :func:`turn_entry_rows` without its cancellation; ``exp(lam (t_i - T))``
    is ``exp(lam (t_i - t_j)) exp(lam (t_j - T))`` with ``t_j`` the first sample after ``T``,
    so the grid's :func:`synth.response.grid_factors` serve both parts."""
    T = bank / roll_rate
    good, g, lam, coef, C, D = _resp._modal_step(cl, rows, eig, 0)
    K, n_t = t.shape
    out = np.empty((K, C.shape[1], n_t))
    if good.any():
        tg = t[g]
        E = _resp.grid_factors(lam, tg[:, -1] / (n_t - 1), n_t)
        w_inv, w_small = _resp._phi_weights(lam, coef)
        early = _resp.grid_sum(w_inv, E) + w_small.sum(axis=2)[..., None] * tg[:, None]
        late = tg > T
        j = np.where(late.any(axis=1), np.argmax(late, axis=1), n_t)
        tj = np.take_along_axis(tg, np.minimum(j, n_t - 1)[:, None], axis=1)  # (K, 1)
        small = np.abs(lam) < 1e-12
        phi_T = np.where(small, T, np.expm1(lam * T) / np.where(small, 1.0, lam))
        cs = coef * (np.exp(lam * (tj - T)) * phi_T)[:, None, :]  # modal states at t_j
        # free decay from t_j on the grid's own offsets: sum_n cs_n (1 + expm1(lam_n i dt))
        decay = (_resp.grid_sum(cs, E) + cs.sum(axis=2)[..., None]).real
        shift = np.clip(np.arange(n_t)[None, :] - j[:, None], 0, n_t - 1)
        decay = np.take_along_axis(decay, np.broadcast_to(shift[:, None], decay.shape), axis=2)
        out[g] = np.where(late[:, None, :], decay, early.real + D[g])
    for k in np.flatnonzero(~good):  # ill-conditioned eigenvectors: the reference path
        one = _resp.ClosedLoop(cl.A[k], cl.B[k], cl.C[k], cl.D[k])
        out[k] = turn_entry_rows(one, 1.0, bank / roll_rate, t[k], rows)
    return out * roll_rate


def participation(A: np.ndarray, eig=None) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues of ``A`` and the participation factors ``|v_ki w_ik|`` (states x modes),
    which do not depend on the states' units; ``eig``: ``np.linalg.eig(A)`` if computed."""
    lam, V = np.linalg.eig(A) if eig is None else eig
    W = np.linalg.inv(V)
    return lam, np.abs(V * W.T)


def dutch_roll(A: np.ndarray, eig=None) -> complex | None:
    """The Dutch-roll eigenvalue (upper half-plane) of ``A``: the oscillatory mode in which the
    sideslip ``v`` and the yaw rate ``r`` (states 0 and 2) participate most.  None if no
    oscillatory mode involves them."""
    lam, part = participation(A, eig)
    osc = lam.imag > 1e-6
    if not osc.any():
        return None
    score = np.where(osc, part[0] + part[2], -1.0)
    return complex(lam[int(np.argmax(score))])


def dutch_roll_batch(eig) -> list[complex | None]:
    """:func:`dutch_roll` of each matrix of a stack, from its ``np.linalg.eig``."""
    lam, V = eig
    part = np.abs(V * np.swapaxes(np.linalg.inv(V), -1, -2))
    osc = lam.imag > 1e-6
    score = np.where(osc, part[:, 0] + part[:, 2], -1.0)
    best = np.argmax(score, axis=1)
    return [complex(lam[k, best[k]]) if osc[k].any() else None for k in range(lam.shape[0])]


def damping(lam: complex | None) -> float:
    """Damping ratio of the eigenvalue ``lam`` (nan for None)."""
    if lam is None:
        return math.nan
    return float(-lam.real / abs(lam))


def broken_loop(
    cl: _resp.ClosedLoop, drive: LateralDrive, channel: int, omega: np.ndarray
) -> np.ndarray:
    """Loop transfer ``L(j omega)`` of a :func:`close_lateral` loop broken at the commanded
    deflection of ``channel`` (0 aileron, 1 rudder), the other loop (and the coordination)
    closed; ``1 + L`` is the return difference, as in :func:`synth.response.loop_margins`."""
    n, N = drive.A.shape[0], cl.A.shape[0]
    bu = np.zeros(N)
    bu[:n] = drive.B[:, channel]
    k = cl.C[OUTPUTS.index("aileron_cmd" if channel == 0 else "rudder_cmd")]
    A = cl.A - np.outer(bu, k)  # the closed loop without this channel's feedback
    lam, V = np.linalg.eig(A)
    # modal form: L = -k V diag(1 / (j w - lam)) V^-1 bu  (one eig instead of a solve per w)
    left, right = k @ V, np.linalg.solve(V, bu.astype(complex))
    return -((left * right)[None, :] / (1j * omega[:, None] - lam[None, :])).sum(axis=1)


class BrokenYawLoop:
    """The yaw loop of :func:`close_lateral` broken at the rudder command, for any yaw gains with
    the roll loop (and the coordination) fixed: :func:`broken_loop` ``(cl, drive, 1, omega)``.

    Breaking the loop removes the yaw gains from the dynamics: the broken-loop matrix is the
    drive with the roll loop closed and the yaw integrator, the same for every yaw gain set, and
    ``L = -k(jw I - A)^-1 b`` depends on the gains only through the rudder command's state row
    ``k = (FF + kp) r_cmd - kp r + ki xi_r``, linearly.  So the three responses of ``r_cmd``,
    ``r`` and ``xi_r`` are computed once (modal form, as :func:`broken_loop`) and every
    candidate's loop is their combination."""

    def __init__(self, drive: LateralDrive, roll: RateGains, omega: np.ndarray):
        zero = RateGains(1.0, 1.0, 0.0, 0.0, 0.0)
        cl = close_lateral(drive, roll, zero)  # yaw gains 0: nothing to break
        n, N = drive.A.shape[0], cl.A.shape[0]
        bu = np.zeros(N)
        bu[:n] = drive.B[:, 1]
        k_turn = drive.turn_gains[0]
        rows = np.zeros((3, N))
        rows[0, 3] = k_turn  # r_cmd = k_turn phi (+ r_ext)
        rows[1, 2] = 1.0  # r
        rows[2, n + 1] = 1.0  # yaw integrator
        lam, V = np.linalg.eig(cl.A)
        right = np.linalg.solve(V, bu.astype(complex))
        res = (rows @ V) * right[None, :]  # (3, N) modal residues
        self.H = (res[:, None, :] / (1j * omega[None, :, None] - lam[None, None, :])).sum(axis=2)

    def __call__(self, yaws: list[RateGains]) -> np.ndarray:
        """``L(j omega)`` of each of ``yaws``, shape ``(len(yaws), len(omega))``."""
        c = np.array([[g.ff + g.kp, -g.kp, g.ki] for g in yaws])
        return -np.einsum("kj,jw->kw", c, self.H)
