"""Third-party flight data for the identification paper: JSBSim flies a model open loop from its
trim with elevator doublets, and this writes

  OUT/flight.csv   t_s,x1,x2,x3,x4,u — the recorded deviations from trim, sampled at 20 Hz, with
                   seeded measurement noise: x = (V m/s, flight-path angle rad, pitch rate rad/s,
                   angle of attack rad), u = elevator deflection rad (JSBSim's sign: > 0 nose down)
  OUT/model.toml   the paper's model structure with the known elements (a11, a12, a14, a21, b)
                   from JSBSim's own linearization (FGLinearization) at the trim, the same
                   linearization's u24, u31, u33, u34 as the reference to compare estimates with,
                   and an a-priori guess 2 % off them
  OUT/linearization.json  JSBSim's longitudinal A and b in those coordinates, its eigenvalues, and
                   how far the matrix is from the paper's structure (the entries it sets to zero)

With --hold-altitude the aircraft is put back to its trim altitude after every JSBSim step
(velocities and attitude untouched), so the air density stays the trim's: the paper's 4-state
model has no altitude state, and JSBSim's phugoid is otherwise coupled to density (see README).

usage: longitudinal.py MODEL ALTITUDE_FT SPEED_KTS OUT_DIR [SEED] [--hold-altitude]
"""

import json
import math
import os
import random
import sys

import jsbsim

from jsbsim_trim import trimmed
import numpy as np

FT = 0.3048
# Measurement noise, per sample (half the paper's Table 2: sigma of V, theta, omega_z, alpha).
SIGMA = [1.25, 1.765e-3, 4.0e-3, 6.0e-3]
DT = 0.05
DURATION = 300.0


def elevator_program(t):
    """Normalised elevator command increment: a long doublet for the phugoid, 3-2-1-1s for the
    short period (as the paper's simulated record)."""
    def pulse(start, width, amp):
        return amp if start <= t < start + width else 0.0
    u = 0.0
    # phugoid: long doublet 15 s + 15 s
    u += pulse(20.0, 15.0, 0.02) - pulse(35.0, 15.0, 0.02)
    # short period: 3-2-1-1 at 5 s and at 150 s, 1 s steps
    for s0 in (5.0, 150.0):
        u += pulse(s0, 3.0, 0.06) - pulse(s0 + 3.0, 2.0, 0.06) + pulse(s0 + 5.0, 1.0, 0.06) - pulse(s0 + 6.0, 1.0, 0.06)
    return u


def main():
    args = [a for a in sys.argv[1:] if a != "--hold-altitude"]
    hold = len(args) < len(sys.argv) - 1
    model, alt, kts, out = args[0], float(args[1]), float(args[2]), args[3]
    seed = int(args[4]) if len(args) > 4 else 1
    os.makedirs(out, exist_ok=True)
    fdm = trimmed(model, alt, kts)
    lin = jsbsim.FGLinearization(fdm)
    x, u = list(lin.x_names), list(lin.u_names)
    A, B = np.array(lin.system_matrix), np.array(lin.input_matrix)
    idx = [x.index(n) for n in ("Vt", "Theta", "Q", "Alpha")]
    a = A[np.ix_(idx, idx)]
    b = B[idx, u.index("DeCmd")]
    # (Vt ft/s, pitch attitude, q, alpha) -> (V m/s, flight-path angle = attitude - alpha, q, alpha)
    T = np.array([[FT, 0, 0, 0], [0, 1, 0, -1], [0, 0, 1, 0], [0, 0, 0, 1]])
    ap = T @ a @ np.linalg.inv(T)
    # The elevator: deflection per unit command, measured as the FCS answers a step.
    e0 = fdm["fcs/elevator-pos-rad"]
    probe = trimmed(model, alt, kts)
    probe["fcs/elevator-cmd-norm"] = probe["fcs/elevator-cmd-norm"] + 0.1
    probe.run()
    per_cmd = (probe["fcs/elevator-pos-rad"] - e0) / 0.1
    bp = (T @ b) / per_cmd
    eig = np.linalg.eigvals(ap)
    structure_zeros = {"a13": ap[0, 2], "a22": ap[1, 1], "a23": ap[1, 2], "a32": ap[2, 1],
                       "a42": ap[3, 1], "a43-1": ap[3, 2] - 1.0, "a41+a21": ap[3, 0] + ap[1, 0],
                       "a44+u24": ap[3, 3] + ap[1, 3]}
    truth = {"u24": ap[1, 3], "u31": ap[2, 0], "u33": ap[2, 2], "u34": ap[2, 3]}
    # Fly it: open loop from trim, the elevator program on top of the trim command.
    fdm = trimmed(model, alt, kts)
    v0, th0, a0, cmd0 = fdm["velocities/vt-fps"] * FT, fdm["attitude/theta-rad"], fdm["aero/alpha-rad"], fdm["fcs/elevator-cmd-norm"]
    e0 = fdm["fcs/elevator-pos-rad"]
    h0 = fdm["position/h-sl-ft"]
    step = fdm.get_delta_t()
    every = int(round(DT / step))
    rng = random.Random(seed)
    rows = []
    k = 0
    while k * step <= DURATION + 1e-9:
        t = k * step
        if k % every == 0:
            alpha = fdm["aero/alpha-rad"]
            xs = [fdm["velocities/vt-fps"] * FT - v0, (fdm["attitude/theta-rad"] - alpha) - (th0 - a0),
                  fdm["velocities/q-rad_sec"], alpha - a0]
            noisy = [v + rng.gauss(0.0, s) for v, s in zip(xs, SIGMA)]
            # The elevator deflection applied from t to the next sample (the FCS scales the
            # command without lag), so the record's input is not one step late at every edge.
            rows.append((round(t, 6), *noisy, elevator_program(t) * per_cmd))
        fdm["fcs/elevator-cmd-norm"] = cmd0 + elevator_program(t)
        fdm.run()
        if hold:
            fdm["position/h-sl-ft"] = h0
        k += 1
    with open(os.path.join(out, "flight.csv"), "w") as f:
        f.write(f"# JSBSim {jsbsim.__version__} {model}, open loop from trim at {alt} ft, {kts} kt "
                f"calibrated{', altitude held' if hold else ''}; {DT} s samples; seeded noise sigma {SIGMA} (seed {seed})\n")
        f.write("t_s,x1,x2,x3,x4,u\n")
        for r in rows:
            f.write(",".join(repr(float(v)) for v in r) + "\n")
    prior = {k: v * 1.02 for k, v in truth.items()}
    fmt = lambda v: repr(float(v))
    with open(os.path.join(out, "model.toml"), "w") as f:
        f.write(f"""# JSBSim {jsbsim.__version__} `{model}` at {alt} ft, {kts} kt calibrated, trimmed level flight:
# the known elements and the reference unknowns are JSBSim's own linearization (FGLinearization),
# in x = (V m/s, flight-path angle, pitch rate, angle of attack), u = elevator rad.
# Written by tools/jsbsim/longitudinal.py; the prior is the reference 2 % off.
name = "JSBSim {model}, {alt} ft, {kts} kt"

[condition]
description = "JSBSim {model} trimmed at {alt} ft, {kts} kt calibrated"
altitude_m = {fmt(alt * FT)}
speed_mps = {fmt(v0)}
mass_kg = {fmt(fdm['inertia/weight-lbs'] * 0.45359237)}

[known]
a11 = {fmt(ap[0, 0])}
a12 = {fmt(ap[0, 1])}
a14 = {fmt(ap[0, 3])}
a21 = {fmt(ap[1, 0])}
b = [{", ".join(fmt(v) for v in bp)}]

[truth]   # JSBSim's linearization: the reference the estimates are compared with
u24 = {fmt(truth['u24'])}
u31 = {fmt(truth['u31'])}
u33 = {fmt(truth['u33'])}
u34 = {fmt(truth['u34'])}

[prior]
u24 = {fmt(prior['u24'])}
u31 = {fmt(prior['u31'])}
u33 = {fmt(prior['u33'])}
u34 = {fmt(prior['u34'])}

[noise]
sigma = [{", ".join(fmt(s) for s in SIGMA)}]

[simulation]
dt_s = {DT}
duration_s = {DURATION}
substeps = 10

[[simulation.excitation]]
kind = "3211"
start_s = 5.0
step_s = 1.0
amplitude_deg = 2.0

[estimation]
weighting = "identity"
substeps = 10
max_gauss_newton = 60
max_outer = 300
tolerance = 1e-11
min_slow_periods = 1.0
""")
    with open(os.path.join(out, "linearization.json"), "w") as f:
        json.dump({"model": model, "altitude_ft": alt, "speed_kts": kts, "jsbsim_version": jsbsim.__version__,
                   "a": ap.tolist(), "b": bp.tolist(), "truth": truth,
                   "eigenvalues": [[float(e.real), float(e.imag)] for e in eig],
                   "structure_zeros": {k: float(v) for k, v in structure_zeros.items()},
                   "samples": len(rows), "altitude_held": hold}, f, indent=1)


if __name__ == "__main__":
    main()
