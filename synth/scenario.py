"""How each rate loop is flown for its design and its checks (the models and the manoeuvres).

* **roll**: the full lateral model ``(v, p, r, phi)``, aileron loop closed, rudder at trim; a
  roll-rate step of ``[design] roll.step_deg_s``;
* **pitch**: the full longitudinal model ``(u, w, q, theta)``, elevator loop; a pitch-rate step;
* **yaw**: the coordinated turn entry PX4 flies (``fw_att_control``): both lateral loops closed,
  the roll-rate command a pulse to the bank whose coordinated turn rate is ``yaw.step_deg_s``,
  the yaw-rate set-point ``r_sp = g/V cos^2(theta0) phi`` and the roll set-point corrected by
  ``-g/V sin(theta0) cos(theta0) phi`` (the linearised turn coordination).  A yaw-rate step
  with the roll loop open is a flat turn (docs/autopilot.md), not a target.

Disturbance (every axis): a step moment of :data:`DISTURBANCE_FRACTION` of the surface's moment
at full throw, i.e. an added deflection of that fraction of ``max_deflection``.

A :class:`Scenario` evaluates candidate gains of its loop on any :class:`synth.uncertainty.Variant`
of the airframe: margins (loop broken at the controller output), closed-loop stability, the
reference manoeuvre and the disturbance response, batched over candidates.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field

import numpy as np

from geometry.conventions import G0
from synth import loops as _loops
from synth.kernels import step_quantity_rows, strided_propagate, turn_quantity_rows
from synth.plants import _control_sign
from synth.uncertainty import Variant

#: The step disturbance moment, as a fraction of the surface's moment at full throw.
DISTURBANCE_FRACTION = 0.1
#: A closed-loop mode that takes longer than this to double [s] is not the rate loop's (the
#: spiral, the phugoid: attitude and TECS loops hold them), so it does not fail stability.
SLOW_DOUBLING_S = 5.0
#: Loop crossings below this multiple of the phugoid frequency estimate ``sqrt(2) g / V`` are not
#: rate-loop margins: the pitch-attitude / TECS loops hold the phugoid and the spiral.
SLOW_CROSSING_FACTOR = 1.5
#: The manoeuvre quantities of a response, in the kernels' column order.
QUANTITIES = ("overshoot", "peak", "rise", "iae")
#: Step and disturbance windows [s] for the design search and for the reported responses.
DESIGN_WINDOW_S = 2.0
REPORT_WINDOW_S = 5.0
#: The design search samples its responses every this many controller samples.
DESIGN_STRIDE = 3
#: ... and the reported responses (plots, metrics) every this many.
REPORT_STRIDE = 2


@dataclass(frozen=True)
class Evaluation:
    """Candidate gains evaluated on one variant (arrays over candidates)."""

    gm_db: np.ndarray
    pm_deg: np.ndarray
    gr_db: np.ndarray  # gain-reduction margin (< 0), -inf when none
    w_gc: np.ndarray  # rad/s
    stable: np.ndarray  # bool (slow divergences allowed, see SLOW_DOUBLING_S)
    overshoot: np.ndarray  # % of the command (yaw: of the final turn rate)
    peak_deflection: np.ndarray  # rad, designed input
    rise_time: np.ndarray  # s, 10-90 %
    iae: np.ndarray  # s, integrated |tracking error| of the manoeuvre / its final value
    dist_peak: np.ndarray  # rad/s, peak rate after the disturbance step
    dist_recovery: np.ndarray  # s, until |rate| stays within 10 % of that peak


@dataclass
class Scenario:
    """One axis' loops on one airframe (continuous, torque convention)."""

    axis: str
    model: str  # "lon" | "lat"
    A: np.ndarray
    B: np.ndarray  # (n, m): the inputs the loops drive
    rate_index: tuple[int, ...]
    loop: int  # index of the loop under design
    ff: np.ndarray  # (m,) feed-forward [rad per rad/s], fixed
    kp: np.ndarray  # (m,) the other loops' gains (entry ``loop`` is the candidate's)
    ki: np.ndarray
    Rx: np.ndarray  # (m, n) set-point dependence on the airframe state
    command: float  # rad/s, the reference manoeuvre's amplitude (yaw: the turn rate)
    limit: float  # rad, max deflection of the designed input
    sample_time: float  # s
    pulse: float = math.inf  # s, roll pulse of the turn entry (yaw)
    roll_command: float = 0.0  # rad/s (yaw: the roll-rate pulse)
    turn_gain: float = 0.0  # r_sp per phi (yaw) [1/s]
    slow_crossing: float = 0.0  # rad/s, loop crossings below it are the outer loops' (margins)
    _plants: dict = field(default_factory=dict, repr=False)
    _broken: dict = field(default_factory=dict, repr=False)
    _prepared: set = field(default_factory=set, repr=False)
    _stacks: dict = field(default_factory=dict, repr=False)  # stacked per variant tuple

    def plant(self, v: Variant) -> _loops.DiscretePlant:
        """The variant's sampled airframe (cached per variant; the transport delay does not
        change the sampled matrices, so variants differing only in it share them)."""
        p = self._plants.get(v)
        if p is None:
            same = self._plants.get(dataclasses.replace(v, delay=0.0))
            if same is None:
                A, B = v.apply(self.A, self.B, self.model)
                af = _loops.Airframe(A, B, self.rate_index)
                same = _loops.discretize(af, v.servo_tau, self.sample_time, 0.0)
                self._plants[dataclasses.replace(v, delay=0.0)] = same
            d = _loops.delay_samples(v.delay, self.sample_time)
            p = same if d == same.delay else dataclasses.replace(same, delay=d)
            self._plants[v] = p
        return p

    def prepare(self, variants) -> None:
        """Sample every variant's plant (one batched matrix exponential) and find its broken-loop
        response (one compiled call per state size) ahead of the search, which then asks for
        them one variant at a time."""
        if self._prepared.issuperset(variants):
            return
        new = list(dict.fromkeys(dataclasses.replace(v, delay=0.0) for v in variants))
        new = [v for v in new if v not in self._plants]
        if new:
            AB = [v.apply(self.A, self.B, self.model) for v in new]
            plants = _loops.discretize_many(
                np.array([a for a, _ in AB]),
                np.array([b for _, b in AB]),
                [v.servo_tau for v in new],
                self.rate_index,
                self.sample_time,
                [0.0] * len(new),
            )
            self._plants.update(zip(new, plants, strict=True))
        omega = _loops.frequency_grid(self.sample_time)
        key = (omega.size, float(omega[0]), float(omega[-1]))
        # a single loop's delay corners come from the undelayed response (broken())
        need = [
            v
            for v in dict.fromkeys(
                dataclasses.replace(v, delay=0.0) if len(self.ff) == 1 else v for v in variants
            )
            if (v, *key) not in self._broken
        ]
        by_delay: dict[int, list[Variant]] = {}
        for v in need:
            by_delay.setdefault(self.plant(v).delay, []).append(v)
        for vs in by_delay.values():
            plants = [self.plant(v) for v in vs]
            R, Y = _loops.broken_loop_responses(
                plants, self.loop, omega, (self.ff, self.kp, self.ki), self._Rx(plants[0])
            )
            for i, v in enumerate(vs):
                self._broken[(v, *key)] = (R[i], Y[i])
        self._prepared.update(variants)

    def _Rx(self, p: _loops.DiscretePlant) -> np.ndarray:
        R = np.zeros((p.n_inputs, p.n_states))
        R[:, : self.A.shape[0]] = self.Rx
        return R

    def gains(self, kp, ki, ff_loop=None) -> tuple[np.ndarray, ...]:
        """(nc, m) arrays of every loop's ff, kp, ki with the candidates in loop ``loop`` (and
        its feed-forward ``ff_loop``: one value or one per candidate; default :attr:`ff`)."""
        nc, m = len(kp), len(self.ff)
        ff, KP, KI = np.empty((nc, m)), np.empty((nc, m)), np.empty((nc, m))
        ff[:], KP[:], KI[:] = self.ff, self.kp, self.ki
        if ff_loop is not None:
            ff[:, self.loop] = ff_loop
        KP[:, self.loop], KI[:, self.loop] = kp, ki
        return ff, KP, KI

    def broken(self, v: Variant, omega=None) -> tuple[np.ndarray, np.ndarray]:
        """The designed loop broken at its controller output on ``v``: the responses ``(R, Y)``
        on ``omega`` [rad/s] (default :func:`synth.loops.frequency_grid`) of
        :func:`synth.loops.broken_loop_response`, independent of the designed loop's gains
        (cached per variant and grid)."""
        omega = _loops.frequency_grid(self.sample_time) if omega is None else omega
        key = (v, omega.size, float(omega[0]), float(omega[-1]))
        RY = self._broken.get(key)
        if RY is None:
            p = self.plant(v)
            if len(self.ff) == 1 and p.delay:
                # a single loop's broken response is the plant's behind the loop's own delay
                # line, z^-(1 + d): computed once without the transport delay
                R0, Y0 = self.broken(dataclasses.replace(v, delay=0.0), omega)
                shift = np.exp(-1j * omega * self.sample_time * p.delay)
                RY = (R0 * shift, Y0 * shift)
            else:
                RY = _loops.broken_loop_response(
                    p, self.loop, omega, (self.ff, self.kp, self.ki), self._Rx(p)
                )
            self._broken[key] = RY
        return RY

    def loop_margins(self, v: Variant, kp, ki, ff_loop=None, omega=None):
        """Margins of the designed loop broken at its controller output, per candidate
        (:func:`synth.loops.margins`); ``ff_loop``: the loop's feed-forward, one value or one
        per candidate (default :attr:`ff`)."""
        omega = _loops.frequency_grid(self.sample_time) if omega is None else omega
        R, Y = self.broken(v, omega)
        ff = float(self.ff[self.loop]) if ff_loop is None else ff_loop
        return _loops.margins(omega, R, Y, ff, kp, ki, self.sample_time, self.slow_crossing)

    def _loop_ff(self, requests) -> np.ndarray:
        """The designed loop's feed-forward of every candidate of ``requests`` ``[(variant, kp,
        ki, ff_loop), ...]``, concatenated (``ff_loop`` None: :attr:`ff`'s)."""
        F = float(self.ff[self.loop])
        if all(r[3] is None for r in requests):
            return np.full(sum(len(r[1]) for r in requests), F)
        parts = []
        for _, a, _, f in requests:
            if not (isinstance(f, np.ndarray) and f.shape == (len(a),)):
                f = np.broadcast_to(F if f is None else f, (len(a),))
            parts.append(f)
        return np.concatenate(parts)

    def closed(self, v: Variant, kp, ki, ff_loop=None) -> _loops.ClosedLoop:
        p = self.plant(v)
        return _loops.closed_loop(p, *self.gains(kp, ki, ff_loop), self._Rx(p))

    @functools.cached_property
    def ff_in_loop(self) -> bool:
        """True when the set-point depends on the state (yaw: the coordination), so the
        feed-forward changes the closed loop and responses are not linear in it."""
        return bool(np.any(self.Rx[self.loop]))

    def evaluate(
        self,
        v: Variant,
        kp,
        ki,
        betas=(1.0,),
        window: float = DESIGN_WINDOW_S,
        stride: int = DESIGN_STRIDE,
    ) -> Evaluation:
        """:meth:`evaluate_many` on one variant."""
        return self.evaluate_many([v], kp, ki, betas, window, stride)[0]

    def evaluate_many(
        self,
        variants,
        kp,
        ki,
        betas=(1.0,),
        window: float = DESIGN_WINDOW_S,
        stride: int = DESIGN_STRIDE,
        mask: np.ndarray | None = None,
    ) -> list[Evaluation]:
        """Every design quantity of candidates ``(kp, ki)`` on each of ``variants``, for the
        designed loop's feed-forward ``beta * ff`` of each of ``betas``: step quantities are
        (nb, nc) arrays, margins and the disturbance (independent of the feed-forward) (nc,) --
        except for yaw, whose feed-forward enters the loop (:attr:`ff_in_loop`): there every
        quantity but the disturbance is (nb, nc), and ``mask`` (nb, nc) limits the simulations
        to those pairs (the others come back failing: infinite overshoot).  The variants'
        closed loops are simulated as one stack; an unstable design has infinite overshoot and
        peak deflection."""
        kp, ki = np.atleast_1d(np.asarray(kp, float)), np.atleast_1d(np.asarray(ki, float))
        betas = np.atleast_1d(np.asarray(betas, float))
        self.prepare(variants)
        if self.ff_in_loop:
            return self._evaluate_turn(variants, kp, ki, betas, window, stride, mask)
        ys, loops = self.simulate_loops([(v, kp, ki, None) for v in variants], window, stride)
        out = []
        for v, y, A in zip(variants, ys, loops, strict=True):
            mg = self.loop_margins(v, kp, ki)
            stable = stable_loops(A, self.sample_time)
            q = self.step_quantities(y, betas[:, None], stride)
            os_, peak = unstable_as_failed(stable[None], q)
            dpk, drec = self.disturbance_quantities(y, stride)
            out.append(
                Evaluation(
                    mg["gm_db"],
                    mg["pm_deg"],
                    mg["gr_db"],
                    mg["w_gc"],
                    stable,
                    os_,
                    peak,
                    q["rise"],
                    q["iae"],
                    dpk,
                    drec,
                )
            )
        return out

    def _evaluate_turn(self, variants, kp, ki, betas, window, stride, mask) -> list[Evaluation]:
        """:meth:`evaluate_many` of the coordinated turn entry (yaw): each beta its own closed
        loop, so its own margins and stability."""
        F, nc, nb = float(self.ff[self.loop]), len(kp), len(betas)
        mask = np.ones((nb, nc), bool) if mask is None else np.asarray(mask, bool)
        sels = [np.flatnonzero(mask[ib]) for ib in range(nb)]
        reqs = [
            (v, kp[s], ki[s], b * F)
            for v in variants
            for b, s in zip(betas, sels, strict=True)
            if s.size
        ]
        ys, loops = self.simulate_loops(reqs, window, stride)
        ys, loops = iter(ys), iter(loops)
        out = []
        for v in variants:
            gm, pm, gr, wgc, os_, peak, rise, iae = (
                np.full((nb, nc), x)
                for x in (np.inf, np.inf, -np.inf, np.nan, np.inf, np.inf, np.inf, np.inf)
            )
            stable = np.ones((nb, nc), bool)
            dpk, drec = np.full(nc, np.inf), np.full(nc, np.inf)
            for ib, (b, sel) in enumerate(zip(betas, sels, strict=True)):
                if sel.size == 0:
                    continue
                y = next(ys)
                mg = self.loop_margins(v, kp[sel], ki[sel], b * F)
                gm[ib, sel], pm[ib, sel] = mg["gm_db"], mg["pm_deg"]
                gr[ib, sel], wgc[ib, sel] = mg["gr_db"], mg["w_gc"]
                st = stable_loops(next(loops), self.sample_time)
                q = self.turn_quantities(y, stride)
                stable[ib, sel] = st
                os_[ib, sel], peak[ib, sel] = unstable_as_failed(st, q)
                rise[ib, sel], iae[ib, sel] = q["rise"], q["iae"]
                first = ~np.isfinite(dpk[sel])  # the disturbance of the first beta evaluated
                dp, dr = self.disturbance_quantities(y, stride)
                dpk[sel[first]], drec[sel[first]] = dp[first], dr[first]
            out.append(Evaluation(gm, pm, gr, wgc, stable, os_, peak, rise, iae, dpk, drec))
        return out

    # -- the pieces of an evaluation, for the search to compute only what it needs ----------

    def _build(self, plants, which, kp, ki, ff_loop, variants=None):
        """The design simulation of candidates on plants of one layout (candidate ``c`` on
        ``plants[which[c]]``): ``(closed-loop matrices (nc, N, N), input columns (nc, N, q),
        output rows)``.  Roll and pitch (``ff_loop`` None): columns FF part, feedback part,
        disturbance -- the command enters as ``(FF + kp)`` at the command slot and ``Ts`` at the
        integrator, so the response to any FF is one linear combination of the first two;
        rows: rate, surface.  Yaw: the roll-rate command column and the disturbance; rows:
        yaw rate, rudder, bank (the search's own simulations, without the disturbance:
        :mod:`synth.memo_kernels`)."""
        j = self.loop
        p = plants[0]
        A, B = _loops.closed_loop_stack(
            plants,
            which,
            *self.gains(kp, ki, ff_loop if self.ff_in_loop else None),
            self._Rx(p),
            self._open_stack(variants) if variants is not None else None,
        )
        if self.ff_in_loop:
            dist = DISTURBANCE_FRACTION * self.limit * B[:, :, p.n_inputs + j]
            rows = np.array([p.rate_index[j], p.surface_index(j), 3])
            return A, np.stack([B[:, :, 0], dist], axis=-1), rows
        ns, L, N = _loops._layout(p)
        d0, integ = ns + j * L, ns + p.n_inputs * L + j
        Bu = np.zeros((len(kp), N, 3))
        Bu[:, d0, 0] = 1.0
        Bu[:, d0, 1], Bu[:, integ, 1] = kp, self.sample_time
        Gamma = np.stack([q.Gamma[:, j] for q in plants])[which]
        Bu[:, :ns, 2] = DISTURBANCE_FRACTION * self.limit * Gamma
        return A, Bu, np.array([p.rate_index[j], p.surface_index(j)])

    def _open_stack(self, variants: tuple) -> tuple[np.ndarray, np.ndarray]:
        """The gain-independent parts ``(A0, B0)`` of the variants' closed loops
        (:attr:`synth.loops.DiscretePlant.open_structure`) stacked, kept per variant tuple."""
        key = ("open", variants)
        AB = self._stacks.get(key)
        if AB is None:
            plants = [self.plant(v) for v in variants]
            AB = self._stacks[key] = (
                np.stack([p.open_structure[0] for p in plants]),
                np.stack([p.open_structure[1] for p in plants]),
            )
        return AB

    def simulate(
        self, requests, window: float = DESIGN_WINDOW_S, stride: int = DESIGN_STRIDE
    ) -> list[np.ndarray]:
        """Raw design responses of ``requests`` ``[(variant, kp, ki, ff_loop), ...]`` (each
        kp, ki (nc,)), simulated as one stack: per request (nc, n, q, rows) (:meth:`_build`)."""
        return self.simulate_loops(requests, window, stride)[0]

    def simulate_loops(
        self,
        requests,
        window: float = DESIGN_WINDOW_S,
        stride: int = DESIGN_STRIDE,
    ) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """:meth:`simulate`, and each request's closed-loop matrices (nc, N, N) (for their
        eigenvalues later).  Requests whose plants share a layout (the delay sets the state
        count) are built and simulated as one stack."""
        n = self.samples(window, stride)
        ys: list = [None] * len(requests)
        loops: list = [None] * len(requests)
        groups: dict[int, list[int]] = {}
        for i, (v, *_) in enumerate(requests):
            groups.setdefault(self.plant(v).delay, []).append(i)
        for idx in groups.values():
            plants = [self.plant(requests[i][0]) for i in idx]
            sizes = [len(requests[i][1]) for i in idx]
            which = np.repeat(np.arange(len(idx)), sizes)
            kp = np.concatenate([np.asarray(requests[i][1], float) for i in idx])
            ki = np.concatenate([np.asarray(requests[i][2], float) for i in idx])
            ff = self._loop_ff([requests[i] for i in idx]) if self.ff_in_loop else None
            vs = tuple(requests[i][0] for i in idx)
            A, Bu, rows = self._build(plants, which, kp, ki, ff, vs)
            y = simulate_columns(A, Bu, n, rows, stride)
            a = 0
            for i, k in zip(idx, sizes, strict=True):
                ys[i], loops[i] = y[a : a + k], A[a : a + k]
                a += k
        return ys, loops

    def samples(self, window: float, stride: int) -> int:
        """Samples of a response over ``window`` [s], one every ``stride`` controller samples."""
        return int(round(window / (self.sample_time * stride))) + 1

    def _t(self, y: np.ndarray, stride: int) -> np.ndarray:
        """Sample times [s] of raw responses ``y`` (nc, n, ...)."""
        return np.arange(y.shape[1]) * self.sample_time * stride

    def step_quantities(
        self, y: np.ndarray, betas: np.ndarray, stride: int = DESIGN_STRIDE
    ) -> dict[str, np.ndarray]:
        """Step quantities (roll, pitch) of raw responses ``y`` (nc, n, 3, 2) for feed-forward
        fractions ``betas`` broadcasting against (nc,) (e.g. (nb, 1): (nb, nc) results):
        ``overshoot`` [%], ``peak`` deflection [rad], ``rise`` [s], ``iae`` [s]; stability not
        applied (compiled: :func:`synth.kernels.step_quantity_rows`)."""
        shape = np.broadcast_shapes(np.shape(betas), (y.shape[0],))
        which = np.ascontiguousarray(np.broadcast_to(np.arange(y.shape[0]), shape).ravel())
        bF = np.broadcast_to(np.asarray(betas, float), shape).ravel() * float(self.ff[self.loop])
        q = step_quantity_rows(
            np.ascontiguousarray(y),
            which,
            np.ascontiguousarray(bF),
            self.command,
            self._t(y, stride),
        )
        return {k: q[:, i].reshape(shape) for i, k in enumerate(QUANTITIES)}

    def turn_quantities(self, y3: np.ndarray, stride: int = DESIGN_STRIDE) -> dict[str, np.ndarray]:
        """Turn-entry quantities (yaw) of raw responses ``y3`` (nc, n, 2, 3), as
        :meth:`step_quantities`: the roll pulse is a step minus the same step delayed by the
        pulse (linear, time invariant), the pulse rounded to the stride (compiled:
        :func:`synth.kernels.turn_quantity_rows`)."""
        shift = max(1, int(round(self.pulse / (self.sample_time * stride))))
        q = turn_quantity_rows(
            np.ascontiguousarray(y3),
            self.roll_command,
            shift,
            self.turn_gain,
            self._t(y3, stride),
        )
        return {k: q[:, i].copy() for i, k in enumerate(QUANTITIES)}

    def disturbance_quantities(
        self, y: np.ndarray, stride: int = DESIGN_STRIDE
    ) -> tuple[np.ndarray, np.ndarray]:
        """Peak rate [rad/s] and recovery [s] of the disturbance column of raw responses."""
        col = y[:, :, 1, 0] if self.ff_in_loop else y[:, :, 2, 0]
        return disturbance_metrics(self._t(y, stride), col)

    def responses(
        self, v: Variant, kp: float, ki: float, beta: float = 1.0, window: float = REPORT_WINDOW_S
    ) -> tuple[np.ndarray, ...]:
        """One design's reference manoeuvre and disturbance response at full time resolution:
        ``(t, rate, set_point, surface, dist_rate, dist_surface, poles, states)`` (SI, torque
        convention), ``poles`` in the z-plane, ``states`` the sampled plant states of the
        manoeuvre (n, n_states).

        Both are step responses of the closed loop (one simulation, two input columns); the
        turn entry's roll pulse is the step minus the same step delayed by the pulse's whole
        samples (linear, time invariant: the input is held over each sample)."""
        ff_loop = beta * float(self.ff[self.loop])
        cl = self.closed(v, [kp], [ki], ff_loop)
        p = cl.plant
        j, m = self.loop, p.n_inputs
        n = self.samples(window, REPORT_STRIDE)
        t = np.arange(n) * self.sample_time * REPORT_STRIDE
        pulse_on = t < self.pulse - 1e-12  # the roll pulse's samples (all for roll and pitch)
        rows = np.array([p.rate_index[j], p.surface_index(j)] + list(range(p.n_states)))
        w = np.zeros(2 * m)
        if self.ff_in_loop:  # the turn entry: a roll-rate pulse
            w[0] = self.roll_command
            held = int(np.count_nonzero(pulse_on))
        else:
            w[j] = self.command
            held = n
        wd = np.zeros(2 * m)
        wd[m + j] = DISTURBANCE_FRACTION * self.limit
        Bu = (cl.B[0] @ np.column_stack([w, wd]))[None]
        y = simulate_columns(cl.A, Bu, n, rows, REPORT_STRIDE)[0]  # (n, 2, rows)
        step, dist = y[:, 0].copy(), y[:, 1]
        if held < n:
            step[held:] -= y[: n - held, 0]
        Rx = self._Rx(p)[j]
        set_point = step[:, 2:] @ Rx + np.where(pulse_on, w[j], 0.0)
        return (
            t,
            step[:, 0],
            set_point,
            step[:, 1],
            dist[:, 0],
            dist[:, 1],
            cl.poles[0],
            step[:, 2:],
        )


def simulate_columns(A: np.ndarray, B: np.ndarray, n: int, rows: np.ndarray, stride: int = 1):
    """Step responses of every column of ``B`` (nc, N, q) from rest through ``A`` (nc, N, N):
    array (nc, n, q, len(rows)), one sample per ``stride`` (compiled:
    :func:`synth.kernels.strided_propagate`)."""
    return strided_propagate(
        np.ascontiguousarray(A, float),
        np.ascontiguousarray(B, float),
        np.asarray(rows, np.int64),
        int(n),
        int(stride),
    )


def stable_loops(A: np.ndarray, sample_time: float) -> np.ndarray:
    """(nc,) bool: :func:`rate_loop_stable` of closed-loop matrices ``A`` (nc, N, N)."""
    return rate_loop_stable(np.linalg.eigvals(A), sample_time)


def unstable_as_failed(stable: np.ndarray, q: dict) -> tuple[np.ndarray, np.ndarray]:
    """``(overshoot, peak deflection)`` of quantities ``q`` (:meth:`Scenario.step_quantities`)
    with an unstable design, or one whose deflection is not finite, made infinite: it then
    fails every overshoot and deflection target.  ``stable`` broadcasts against them."""
    bad = ~np.asarray(stable, bool) | ~np.isfinite(q["peak"])
    return np.where(bad, np.inf, q["overshoot"]), np.where(bad, np.inf, q["peak"])


def rate_loop_stable(poles: np.ndarray, sample_time: float) -> np.ndarray:
    """Per candidate: every z-plane pole inside the unit circle, or slower to double than
    :data:`SLOW_DOUBLING_S` (``|z| < 2^(Ts / T)``)."""
    bound = 2.0 ** (sample_time / SLOW_DOUBLING_S)
    mag = np.abs(poles)
    return np.all((mag < 1.0) | ((mag < bound) & (np.abs(np.angle(poles)) < 0.1)), axis=-1)


def turn_overshoot(r: np.ndarray, r_sp: np.ndarray, r_final: np.ndarray) -> np.ndarray:
    """Yaw-rate overshoot in the turn entry [% of the final turn rate]: how far the yaw rate
    rises above the highest set-point it was given, ``(max r - max r_sp) / r_final``.  The
    set-point follows the bank, so an overshoot of the *bank* (the roll loop's) is not counted
    against the yaw loop."""
    rf = np.where(np.asarray(r_final) == 0, np.nan, r_final)
    return np.maximum(0.0, (r.max(axis=-1) - r_sp.max(axis=-1)) / np.abs(rf)) * 100.0


def disturbance_metrics(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Peak |rate| after a step disturbance and the time [s] after which |rate| stays within
    10 % of that peak (inf if it does not within the window)."""
    a = np.abs(y)
    peak = a.max(axis=1)
    outside = a > 0.1 * peak[:, None]
    last = outside.shape[1] - 1 - np.argmax(outside[:, ::-1], axis=1)
    rec = np.where(last >= outside.shape[1] - 1, np.inf, t[np.minimum(last + 1, len(t) - 1)])
    return peak, rec


def single_loop(linear, axis: str, ff: float, command: float, limit: float, Ts: float) -> Scenario:
    """Roll (lateral model, aileron, rudder at trim), pitch (longitudinal model at constant
    airspeed, elevator) or yaw (lateral model, rudder) alone.

    Pitch holds the airspeed (TECS does, with the throttle): in the full longitudinal model a
    held pitch-rate step is a loop in which the speed bleeds away and the phugoid takes over
    after about a second, which is the outer loops' business, not the rate loop's.  The states
    are then (w, q, theta)."""
    from synth.plants import full_matrices

    m, _ = full_matrices(linear, axis)
    A, B = np.asarray(m.A, float), np.asarray(m.B, float)
    k = int(np.flatnonzero(m.C[0])[0])
    model = "lat" if axis != "pitch" else "lon"
    if axis == "pitch":  # drop u (speed held)
        A, B, k, model = A[1:, 1:], B[1:], k - 1, "lon_speed_held"
    return Scenario(
        axis=axis,
        model=model,
        A=A,
        B=B,
        rate_index=(k,),
        loop=0,
        ff=np.array([ff]),
        kp=np.zeros(1),
        ki=np.zeros(1),
        Rx=np.zeros((1, A.shape[0])),
        command=command,
        limit=limit,
        sample_time=Ts,
        slow_crossing=slow_crossing(linear),
    )


def slow_crossing(linear) -> float:
    """The margin floor [rad/s] of :data:`SLOW_CROSSING_FACTOR`."""
    return SLOW_CROSSING_FACTOR * math.sqrt(2.0) * G0 / float(linear.airspeed)


def turn_entry(
    linear,
    roll_gains: tuple[float, float, float],
    ff_yaw: float,
    turn_rate: float,
    roll_rate: float,
    limit: float,
    Ts: float,
) -> Scenario:
    """Yaw in the coordinated turn entry, the roll loop closed with ``roll_gains`` (ff, kp, ki)."""
    lat = linear.lat_arrays
    inputs = tuple(linear.lat_inputs)
    A = np.asarray(lat.A, float)
    Bl = np.asarray(lat.B, float)
    ia, ir = inputs.index("aileron"), inputs.index("rudder")
    sa = _control_sign("roll", float(Bl[1, ia]))
    sr = _control_sign("yaw", float(Bl[2, ir]))
    B = np.column_stack([sa * Bl[:, ia], sr * Bl[:, ir]])
    V, th = float(linear.airspeed), float(linear.theta0)
    kr = G0 / V * math.cos(th) ** 2  # r_sp per phi
    Rx = np.zeros((2, 4))
    Rx[0, 3] = -G0 / V * math.sin(th) * math.cos(th)
    Rx[1, 3] = kr
    phi_turn = turn_rate / kr
    return Scenario(
        axis="yaw",
        model="lat",
        A=A,
        B=B,
        rate_index=(1, 2),
        loop=1,
        ff=np.array([roll_gains[0], ff_yaw]),
        kp=np.array([roll_gains[1], 0.0]),
        ki=np.array([roll_gains[2], 0.0]),
        Rx=Rx,
        command=turn_rate,
        limit=limit,
        sample_time=Ts,
        pulse=phi_turn / roll_rate,
        roll_command=roll_rate,
        turn_gain=kr,
        slow_crossing=slow_crossing(linear),
    )
