"""The JSBSim flight numbers of docs/jsbsim.md: ``python scripts/flight_metrics.py [--amplitude A]``
(tables in markdown).

For each reference aircraft: JSBSim's trim against ours, and ``stripsynth fly``'s metrics (all
maneuvers at ``--amplitude`` of the synthesis' reference steps, 20 s of moderate turbulence,
seed 1) against the linear full-model predictions of the same gains, printed as markdown; with
``--json`` the three ``fly --json`` documents.
"""

from __future__ import annotations

import argparse
import json
import math

from docgen import REFERENCE

from app.fly import fly
from app.pipeline import run_pipeline
from geometry.assembly import load_assembly


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--amplitude", type=float, default=1.0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    docs = {}
    rows = [
        "| aircraft | maneuver | step [deg/s] | peak JSBSim / linear [deg/s] | "
        "rise JSBSim / linear [s] | overshoot JSBSim / linear [%] | max defl. [deg] |",
        "|---|---|---|---|---|---|---|",
    ]
    trims = [
        "| aircraft | alpha JSBSim / ours [deg] | elevator JSBSim / ours [deg] | throttle |",
        "|---|---|---|---|",
    ]
    imax = ["| aircraft | exported IMAX | IMAX 1.0 | linear |", "|---|---|---|---|"]
    gust = [
        "| aircraft | sigma_w [m/s] | turb-down std [m/s] | sigma_p formula [rad/s] | "
        "p-turb std [rad/s] |",
        "|---|---|---|---|---|",
    ]
    turb = [
        "| aircraft | max bank [deg] | max pitch from trim [deg] | rms rate [deg/s] | "
        "at a limit [s] |",
        "|---|---|---|---|---|",
    ]
    for path in REFERENCE:
        name = path.stem
        pipe = run_pipeline(load_assembly(path))
        rep = fly(pipe, turbulence="moderate", amplitude=args.amplitude, stem=name)
        docs[name] = rep.to_json()
        t = rep.trim
        trims.append(
            f"| {name} | {t.alpha_deg:.3f} / {t.ours_alpha_deg:.3f} | "
            f"{t.elevator_deg:.3f} / {t.ours_elevator_deg:.3f} | {t.throttle:.3f} |"
        )
        for m, s in rep.steps.items():
            rows.append(
                f"| {name} | {m} | {math.degrees(s.command):.1f} | "
                f"{math.degrees(s.peak_nonlinear):.2f} / {math.degrees(s.peak_linear):.2f} | "
                f"{s.rise_nonlinear:.4f} / {s.rise_linear:.4f} | {s.overshoot_nonlinear:.1f} / "
                f"{s.overshoot_linear:.1f} | {s.max_deflection_deg:.1f} |"
            )
        u = rep.turbulence
        turb.append(
            f"| {name} | {u['max_bank_deg']:.1f} | {u['max_pitch_deg']:.1f} | "
            f"{u['rms_rate_deg_s']:.0f} | {u['saturated_s']:.2f} |"
        )
        # what-if: the roll step without PX4's integrator clamp binding
        free = fly(
            pipe,
            ("roll_step",),
            amplitude=args.amplitude,
            stem=name,
            param_overrides={"FW_RR_IMAX": 1.0},
        ).steps["roll_step"]
        imax.append(
            f"| {name} | {math.degrees(rep.steps['roll_step'].peak_nonlinear):.1f} | "
            f"{math.degrees(free.peak_nonlinear):.1f} | "
            f"{math.degrees(free.peak_linear):.1f} |"
        )
        gust.append(
            f"| {name} | {' | '.join(f'{v:.2f}' for v in turbulence_intensity(pipe, name))} |"
        )
    if args.json:
        print(json.dumps(docs, indent=2))
        return
    print(f"amplitude {args.amplitude:g} of the reference steps\n")
    print("\n".join(trims) + "\n\n" + "\n".join(rows) + "\n\n" + "\n".join(turb))
    print("\nroll_step peak [deg/s] with the exported FW_RR_IMAX and with 1.0:\n")
    print("\n".join(imax))
    print(
        "\nmoderate turbulence, 20 s: JSBSim's gust std vs the MIL-F-8785C sigma_p of "
        "FGWinds.cpp's formula 1.9 sigma_w / sqrt(L_w b):\n"
    )
    print("\n".join(gust))


def turbulence_intensity(pipe, name: str) -> tuple[float, float, float, float]:
    """(sigma_w [m/s], std of turb-down [m/s], sigma_p formula [rad/s], std of p-turb [rad/s])
    over 20 s of moderate turbulence, seed 1, wings level (the raised start of
    ``Simulator.turbulence``)."""
    import tempfile

    import numpy as np

    from app.fly import Simulator, export_model, px4_params

    with tempfile.TemporaryDirectory() as root:
        export_model(pipe, root, name)
        sim = Simulator(root, name, px4_params(pipe), pipe.aero)
        sim.turbulence("moderate", seed=1)
        f = sim.fdm
        rec = []
        theta0 = math.radians(sim.trim.theta_deg)

        def sp(t, st):
            rec.append(
                (
                    f["atmosphere/turb-down-fps"],
                    f["atmosphere/p-turb-rad_sec"],
                    f["position/h-sl-ft"],
                )
            )
            return sim.att.update(st["att"][0], st["att"][1], 0.0, theta0, st["V"]), np.ones(
                3, bool
            )

        sim.fly("turbulence", 20.0, sp)
    r = np.array(rec)
    sig_w = 0.1 * 50.0  # ft/s: 0.1 W20 below 1000 ft
    b_ft = pipe.aero.reference.b / 0.3048
    h_ft = float(r[:, 2].mean())  # JSBSim's scale length L_w = h above sea level (< 1000 ft)
    sig_p = 1.9 / math.sqrt(h_ft * b_ft) * sig_w
    return sig_w * 0.3048, float(r[:, 0].std() * 0.3048), sig_p, float(r[:, 1].std())


if __name__ == "__main__":
    main()
