"""Trims a JSBSim model and prints, as one JSON object, what `skybus aircraft from-jsbsim` needs:
the lateral part of JSBSim's own linearization (FGLinearization) at the trim, the mass and
geometry, the air data, and the aileron/rudder limits found by stepping the flight-control
system. Everything is in JSBSim's units and axes (ft, slug, rad, US body axes); the conversion
to skybus's aircraft file happens in one place, src/sim/jsbsim.rs.

usage: derive.py MODEL ALTITUDE_FT SPEED_KTS OUT.json

(JSBSim prints its banner on stdout, so the result goes to a file. `skybus` writes this script and
jsbsim_trim.py, both embedded in the binary, into a directory of their own and runs it there.)
"""

import json
import sys

import jsbsim

from jsbsim_trim import trimmed as fdm_at


def surface_limit(model, altitude_ft, speed_kts, cmd, pos):
    """Full deflection (rad) and its rate (rad/s) of a surface, from the FCS's answer to a
    command step to 1: the deflection one step later (the same scale the linearization's
    input matrix is per unit of command; later steps would mix in the aircraft's own motion
    through feedback such as the 737's yaw damper), and the fastest change over 3 s."""
    fdm = fdm_at(model, altitude_ft, speed_kts)
    dt = fdm.get_delta_t()
    start = fdm[pos]
    fdm[cmd] = 1.0
    trace = []
    for _ in range(int(3.0 / dt)):
        fdm.run()
        trace.append(fdm[pos])
    rates = [abs(b - a) / dt for a, b in zip([start] + trace[:-1], trace)]
    full = max(abs(x - start) for x in trace[: max(1, int(0.05 / dt))])
    return full, max(rates)


def main():
    model, altitude_ft, speed_kts = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
    fdm = fdm_at(model, altitude_ft, speed_kts)
    lin = jsbsim.FGLinearization(fdm)
    x, u = list(lin.x_names), list(lin.u_names)
    a, b = lin.system_matrix, lin.input_matrix
    lat = ["Beta", "Phi", "P", "R"]
    for n in lat:
        if n not in x:
            raise SystemExit(f"JSBSim's linearization has no state {n} (it has {x})")
    for n in ["DaCmd", "DrCmd"]:
        if n not in u:
            raise SystemExit(f"JSBSim's linearization has no input {n} (it has {u})")
    out = {
        "model": model,
        "altitude_ft": altitude_ft,
        "speed_kts": speed_kts,
        "jsbsim_version": jsbsim.__version__,
        "states": lat,
        "a": [[float(a[x.index(r)][x.index(c)]) for c in lat] for r in lat],
        "b": [[float(b[x.index(r)][u.index(c)]) for c in ["DaCmd", "DrCmd"]] for r in lat],
        "vt_fps": fdm["velocities/vt-fps"],
        "rho_slug_ft3": fdm["atmosphere/rho-slugs_ft3"],
        "theta_rad": fdm["attitude/theta-rad"],
        "alpha_rad": fdm["aero/alpha-rad"],
        "weight_lbs": fdm["inertia/weight-lbs"],
        "ixx_slug_ft2": fdm["inertia/ixx-slugs_ft2"],
        "izz_slug_ft2": fdm["inertia/izz-slugs_ft2"],
        "wing_area_ft2": fdm["metrics/Sw-sqft"],
        "span_ft": fdm["metrics/bw-ft"],
    }
    out["aileron_max_rad"], out["aileron_rate_rad_s"] = surface_limit(
        model, altitude_ft, speed_kts, "fcs/aileron-cmd-norm", "fcs/left-aileron-pos-rad")
    out["rudder_max_rad"], out["rudder_rate_rad_s"] = surface_limit(
        model, altitude_ft, speed_kts, "fcs/rudder-cmd-norm", "fcs/rudder-pos-rad")
    with open(sys.argv[4], "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
