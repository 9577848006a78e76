"""The trim every JSBSim tool here starts from: straight and level at an altitude and a
calibrated airspeed, engines running."""

import sys

import jsbsim


def trimmed(model, altitude_ft, speed_kts):
    fdm = jsbsim.FGFDMExec(None)
    fdm.set_debug_level(0)
    if not fdm.load_model(model):
        sys.exit(f"JSBSim has no model `{model}`")
    fdm["ic/h-sl-ft"] = altitude_ft
    fdm["ic/vc-kts"] = speed_kts
    fdm["ic/gamma-deg"] = 0.0
    fdm["ic/psi-true-deg"] = 0.0
    fdm.run_ic()
    fdm["propulsion/set-running"] = -1
    try:
        fdm.do_trim(1)
    except Exception as e:  # JSBSim raises TrimFailureException
        sys.exit(f"JSBSim cannot trim `{model}` at {altitude_ft} ft, {speed_kts} kt: {e}")
    return fdm
