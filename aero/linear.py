"""Rigid-body 6-DOF small-perturbation model about trim, and its modes.

Equations (body axes at the trim attitude, flat Earth, constant thrust ``T`` along body x
balancing trim drag, quasi-steady aerodynamics from the same strip model: no alpha-dot terms)::

    m (u' + q w - r v) = X + T - m g sin(theta)
    m (v' + r u - p w) = Y + m g cos(theta) sin(phi)
    m (w' + p v - q u) = Z + m g cos(theta) cos(phi)
    I omega' + omega x I omega = (L, M, N)
    phi' = p + (q sin(phi) + r cos(phi)) tan(theta),   theta' = q cos(phi) - r sin(phi)

linearised by central differences over the states ``u v w p q r phi theta`` and the inputs (one
batched aerodynamic evaluation), then split into ``lon`` (u, w, q, theta) and ``lat``
(v, p, r, phi).  ``dimensional`` derivatives are the aerodynamic parts of the state matrix:
forces per unit mass, moments through ``I^-1`` (so ``L_*`` and ``N_*`` are the primed,
Ixz-coupled ones).  Units: ``X_u, X_w, Z_w, Y_v, M_q, L_p, L_r, N_p, N_r`` [1/s];
``Z_q, Y_r`` [m/s per rad/s]; ``M_w`` [1/(m s)]; ``Z_alpha, Y_beta`` [m/s^2 per rad];
``M_alpha, L_beta, N_beta`` [1/s^2 per rad]; ``*_delta_*`` per rad of input: forces [m/s^2],
moments [1/s^2].
"""

from __future__ import annotations

import math

import numpy as np

from aero.result import LinearModel, Mode, StateArrays
from geometry.conventions import G0

STATES = ("u", "v", "w", "p", "q", "r", "phi", "theta")
LON = ("u", "w", "q", "theta")
LAT = ("v", "p", "r", "phi")


def linear_states(airspeed: float, alpha0: float, controls0: np.ndarray, span: float):
    """Perturbed states for the central differences of the linear model.

    Row 0 the trim; rows 1+2i / 2+2i the +/- perturbation of STATES[i] (i < 6: aerodynamic
    states) and of each input.  phi, theta only enter gravity and kinematics (no aero call).

    Parameters
    ----------
    airspeed : float
        [m/s].
    alpha0 : float
        Trim angle of attack [rad].
    controls0 : ndarray
        (K,) trim inputs [rad].
    span : float
        Reference span [m] (sizes the rate steps).

    Returns
    -------
    vel : ndarray
        (B, 3) body-axis velocities [m/s].
    omega : ndarray
        (B, 3) body rates [rad/s].
    controls : ndarray
        (B, K) inputs [rad].
    steps : ndarray
        (6 + K,) step of each variable (m/s, rad/s, rad).
    """
    x0 = np.array([airspeed * math.cos(alpha0), 0.0, airspeed * math.sin(alpha0), 0, 0, 0])
    hv = 1e-3 * airspeed
    hw = 1e-3 * 2 * airspeed / span
    steps = np.array([hv, hv, hv, hw, hw, hw] + [1e-3] * len(controls0))
    n = len(steps)
    x = np.tile(x0, (1 + 2 * n, 1))
    c = np.tile(np.asarray(controls0, float), (1 + 2 * n, 1))
    for i, h in enumerate(steps):
        for sgn, row in ((1.0, 1 + 2 * i), (-1.0, 2 + 2 * i)):
            if i < 6:
                x[row, i] += sgn * h
            else:
                c[row, i - 6] += sgn * h
    return x[:, :3], x[:, 3:], c, steps


def _rhs(x: np.ndarray, force: np.ndarray, moment: np.ndarray, mass, inertia, thrust):
    """State derivatives (B,8) of the 6-DOF equations for states x (B,8)."""
    u, v, w, p, q, r, phi, th = x.T
    om = x[:, 3:6]
    g = G0
    fx = force[:, 0] + thrust - mass * g * np.sin(th)
    fy = force[:, 1] + mass * g * np.cos(th) * np.sin(phi)
    fz = force[:, 2] + mass * g * np.cos(th) * np.cos(phi)
    du = fx / mass - (q * w - r * v)
    dv = fy / mass - (r * u - p * w)
    dw = fz / mass - (p * v - q * u)
    iom = om @ inertia.T
    dom = np.linalg.solve(inertia, (moment - np.cross(om, iom)).T).T
    dphi = p + (q * np.sin(phi) + r * np.cos(phi)) * np.tan(th)
    dth = q * np.cos(phi) - r * np.sin(phi)
    return np.column_stack([du, dv, dw, dom, dphi, dth])


def linear_from_loads(force, moment, vel, om, steps, trim_pt, airspeed, mass, inertia, inputs):
    """Assemble the linear model from the evaluated perturbations of :func:`linear_states`.

    Parameters
    ----------
    force, moment : ndarray
        (B, 3) aerodynamic force [N] and moment about the CG [N m], body axes, per state.
    vel, om : ndarray
        (B, 3) the states' velocities [m/s] and rates [rad/s].
    steps : ndarray
        The perturbation steps of :func:`linear_states`.
    trim_pt : TrimPoint
        The trim (alpha [rad], thrust [N]).
    airspeed : float
        [m/s].
    mass : float
        [kg].
    inertia : array_like
        (3, 3) inertia about the CG, body axes [kg m^2].
    inputs : tuple of str
        The control inputs, in column order of the controls.

    Returns
    -------
    LinearModel
        ``lon`` / ``lat`` state spaces (SI, rad) and the dimensional derivatives.
    """
    inertia = np.asarray(inertia, float)
    nb = force.shape[0]
    x = np.zeros((nb, 8))
    x[:, :3], x[:, 3:6], x[:, 7] = vel, om, trim_pt.alpha
    k = len(inputs)
    n_aero = 6 + k
    A = np.zeros((8, 8))
    B = np.zeros((8, k))
    Daero = np.zeros((6, 6 + k))  # aero accelerations per state / input
    iinv = np.linalg.inv(inertia)

    fall = _rhs(x, force, moment, mass, inertia, trim_pt.thrust)  # every row at once
    acc = np.column_stack([force / mass, moment @ iinv.T])
    for i in range(n_aero):
        d = (fall[1 + 2 * i] - fall[2 + 2 * i]) / (2 * steps[i])
        if i < 6:
            A[:, i] = d
        else:
            B[:, i - 6] = d
        Daero[:, i] = (acc[1 + 2 * i] - acc[2 + 2 * i]) / (2 * steps[i])
    # phi, theta: gravity and kinematics only (aero unchanged at the trim state)
    for j in (6, 7):
        h = 1e-6
        xp, xm = np.tile(x[0], (1, 1)), np.tile(x[0], (1, 1))
        xp[0, j] += h
        xm[0, j] -= h
        fp = _rhs(xp, force[[0]], moment[[0]], mass, inertia, trim_pt.thrust)
        fm = _rhs(xm, force[[0]], moment[[0]], mass, inertia, trim_pt.thrust)
        A[:, j] = (fp[0] - fm[0]) / (2 * h)
    V = airspeed
    ix = {s: i for i, s in enumerate(STATES)}
    dim: dict[str, float] = {}
    rows = {"X": 0, "Y": 1, "Z": 2, "L": 3, "M": 4, "N": 5}
    for rn, ri in rows.items():
        for sn in ("u", "v", "w", "p", "q", "r"):
            dim[f"{rn}_{sn}"] = float(Daero[ri, ix[sn]])
        dim[f"{rn}_beta"] = float(Daero[ri, ix["v"]] * V)
        dim[f"{rn}_alpha"] = float(Daero[ri, ix["w"]] * V)
        for j, name in enumerate(inputs):
            suf = {"aileron": "delta_a", "elevator": "delta_e", "rudder": "delta_r"}.get(
                name, "delta_f"
            )
            dim[f"{rn}_{suf}"] = float(Daero[ri, 6 + j])
    lon_in = tuple(n for n in ("elevator",) if n in inputs)
    lat_in = tuple(n for n in ("aileron", "rudder") if n in inputs)

    def block(states: tuple[str, ...], ins: tuple[str, ...], name: str) -> StateArrays:
        # plain arrays, not control.ss: the analysis must not import python-control
        # (LinearModel.lon / .lat build the StateSpaces on first access, with these labels)
        idx = [ix[s] for s in states]
        n, cols = len(idx), [inputs.index(c) for c in ins]
        return StateArrays(
            A[np.ix_(idx, idx)],
            B[np.ix_(idx, cols)].reshape(n, len(ins)),
            np.eye(n),
            np.zeros((n, len(ins))),
            states=states,
            inputs=ins,
            outputs=states,
            name=name,
        )

    lon, lat = block(LON, lon_in, "lon"), block(LAT, lat_in, "lat")
    return LinearModel(lon, lat, lon_in, lat_in, dim, float(V), trim_pt.alpha, trim_pt.alpha), A, B


def _mode(name: str, lam: complex) -> Mode:
    wn = float(abs(lam))
    zeta = float(-lam.real / wn) if wn > 0 else 1.0
    stable = lam.real < 0
    real = abs(lam.imag) < 1e-9
    tc = 1.0 / abs(lam.real) if real and lam.real != 0 else None
    t2 = math.log(2.0) / lam.real if lam.real > 0 else None
    return Mode(name, complex(lam), wn, zeta, tc, t2, bool(stable))


def _split(eigs):
    pairs = [e for e in eigs if e.imag > 1e-9]
    reals = sorted([e.real for e in eigs if abs(e.imag) <= 1e-9], key=abs)
    return sorted(pairs, key=abs), reals


def name_modes(lon_eigs, lat_eigs) -> tuple[Mode, ...]:
    """Name the eigenvalues of the longitudinal and lateral models.

    Short period / phugoid (lon), roll / spiral / dutch roll (lat); one mode per complex pair
    (the upper eigenvalue) and per real root.

    Parameters
    ----------
    lon_eigs, lat_eigs : array_like
        Eigenvalues [1/s] of ``lon.A`` and ``lat.A``.

    Returns
    -------
    tuple of Mode
    """
    modes: list[Mode] = []
    pairs, reals = _split(np.asarray(lon_eigs))
    if len(pairs) == 2:
        modes += [_mode("short period", pairs[1]), _mode("phugoid", pairs[0])]
    elif len(pairs) == 1:
        if reals and abs(pairs[0]) < min(abs(r) for r in reals):
            modes.append(_mode("phugoid", pairs[0]))
            modes += [_mode("short period", complex(r)) for r in reals]
        else:
            modes.append(_mode("short period", pairs[0]))
            modes += [_mode("phugoid", complex(r)) for r in reals]
    else:
        modes += [_mode("short period", complex(r)) for r in reals[2:]]
        modes += [_mode("phugoid", complex(r)) for r in reals[:2]]
    pairs, reals = _split(np.asarray(lat_eigs))
    if len(pairs) == 1 and len(reals) == 2:
        modes += [
            _mode("roll", complex(reals[1])),
            _mode("spiral", complex(reals[0])),
            _mode("dutch roll", pairs[0]),
        ]
    elif len(pairs) == 2:
        modes += [_mode("dutch roll", pairs[1]), _mode("roll-spiral", pairs[0])]
    else:
        if reals:
            modes.append(_mode("roll", complex(reals[-1])))
            modes.append(_mode("spiral", complex(reals[0])))
        modes += [_mode("dutch roll", complex(r)) for r in reals[1:-1]]
        modes += [_mode("dutch roll", p) for p in pairs]
    return tuple(modes)
