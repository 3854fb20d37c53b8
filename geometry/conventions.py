"""Axes, units and sign conventions: the one place they are defined.

Every other module of stripsynth imports what it needs from here instead of restating it.

Units
-----
SI inside the code (m, kg, s, rad, N, N m). Degrees appear only at interfaces: assembly files,
CLI/JSON output (keys ending in ``_deg``), GUI fields. Convert with :func:`deg` / :func:`rad`.

Body axes
---------
Origin at the root module's leading edge, mid-span. ``x`` forward, ``y`` right, ``z`` down
(right-handed). Rates ``p, q, r`` are right-hand rotations about ``x, y, z``; positive ``q`` is
nose up, positive ``p`` right wing down, positive ``r`` nose right. Moments ``L, M, N`` likewise.

Flight state
------------
Velocity of the aircraft relative to the air, body axes: ``(u, v, w)``. Angle of attack
``alpha = atan2(w, u)``, sideslip ``beta = asin(v / V)`` (wind from the right is positive beta).
The air velocity seen by a point ``r`` of the aircraft is ``V_rel = -(v_body + omega x r)``.

Stability axes (used for reported derivatives, as AVL): rotated from body axes by ``alpha``
about ``y``; x_s along the trim velocity projected on the symmetry plane.

Lifting-surface strips
----------------------
Each strip has unit vectors ``chord_vec`` (leading edge -> trailing edge, incidence included),
``span_vec`` (along the quarter-chord line, in the panel's ordering) and
``normal = chord_vec x span_vec`` (the side towards which positive local angle of attack lifts).
Panels are ordered left -> right for horizontal-ish surfaces and bottom -> top for vertical ones,
exactly like AVL sections, so that a wing's normal points up (-z) and a fin's normal points left
(-y). The local angle of attack is ``atan2(V_rel . normal, V_rel . chord_vec)``.

Control deflections (AVL's defaults; :data:`CONTROL_INPUTS`)
------------------------------------------------------------
A strip's own flap deflection ``delta_f`` is positive for a right-hand rotation about its span
vector, which moves the trailing edge towards ``-normal`` (trailing edge down on a wing) and adds
lift along ``normal``. An input ``delta`` moves the strip by ``delta_f = gain * delta``:

* ``elevator`` positive = trailing edges down (``Cm_delta_e < 0``): gain +1 on every horizontal
  tail strip and, for elevons and ruddervators, on both sides.
* ``aileron`` positive = right trailing edge down, left up (``Cl_delta_a < 0``): gain +1 on the
  right (y > 0) strips, -1 on the left.
* ``rudder`` positive = trailing edge towards +y (``Cn_delta_r > 0``): gain +1 on fins (ordered
  bottom -> top, their normal is -y); for ruddervators +1 on the right panel, -1 on the left.
* ``flap`` positive = trailing edges down on both sides (not used for trim or rate loops).

Elevon mixing: ``delta_f = elevator +- aileron``; ruddervator mixing: ``delta_f = elevator +-
rudder``, with the signs above. Autopilot gains (``synth``) are positive numbers in the
autopilot's torque convention (positive command = positive body moment), so the derivative signs
are absorbed there.

Non-dimensional derivatives
---------------------------
As AVL: stability axes, per radian (controls too: per radian of the input), rates normalised as
``p b / 2V``, ``q c / 2V``, ``r b / 2V``; reference area ``S`` = projected wing area, span ``b`` =
wing tip-to-tip span, chord ``c`` = wing mean aerodynamic chord.

Inertia
-------
``inertia`` is the 3x3 tensor about the CG in body axes, ``I = sum m (|r|^2 1 - r r^T)``; the
products reported are ``Ixz = sum m x z`` (Etkin), so the tensor's (0, 2) entry is ``-Ixz``.
"""

from __future__ import annotations

import math

import numpy as np

G0 = 9.80665  # m/s^2, standard gravity
RHO_SEA_LEVEL = 1.225  # kg/m^3, ISA sea level

#: Control inputs a strip can respond to, in the order used for arrays and state-space inputs.
CONTROL_INPUTS: tuple[str, ...] = ("aileron", "elevator", "rudder", "flap")

#: Body-axis unit vectors.
X_AXIS = np.array([1.0, 0.0, 0.0])
Y_AXIS = np.array([0.0, 1.0, 0.0])
Z_AXIS = np.array([0.0, 0.0, 1.0])
#: Direction of the free stream past the aircraft in cruise (air moves aft): wakes trail along it.
AFT = -X_AXIS


def deg(x):
    """Radians -> degrees (scalars or arrays)."""
    return np.degrees(x)


def rad(x):
    """Degrees -> radians (scalars or arrays)."""
    return np.radians(x)


def isa_density(altitude: float) -> float:
    """ISA troposphere density [kg/m^3] at geometric altitude [m] (valid 0-11 km)."""
    t = 288.15 - 0.0065 * altitude
    return RHO_SEA_LEVEL * (t / 288.15) ** (G0 / (287.05287 * 0.0065) - 1.0)


def isa_viscosity(altitude: float) -> float:
    """Dynamic viscosity [Pa s] by Sutherland's law at the ISA temperature of ``altitude`` [m]."""
    t = 288.15 - 0.0065 * altitude
    return 1.458e-6 * t**1.5 / (t + 110.4)


def reynolds(airspeed: float, chord, density: float, altitude: float = 0.0):
    """Chord Reynolds number for ``airspeed`` [m/s], ``chord`` [m], ``density`` [kg/m^3]."""
    return density * airspeed * np.asarray(chord) / isa_viscosity(altitude)


def rotation_y(angle: float) -> np.ndarray:
    """Right-hand rotation matrix about body y by ``angle`` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def body_to_stability(alpha: float) -> np.ndarray:
    """Matrix taking body-axis vectors to stability axes at angle of attack ``alpha`` [rad]."""
    return rotation_y(alpha)  # x_s = cos(a) x_b + sin(a) z_b: the inverse of rotating by -alpha
