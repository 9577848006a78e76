"""JSBSim in the loop: flies a JSBSim model in real time and exchanges UDP datagrams with a
skybus deployment's udp-gateway, in JSBSim's own units and axes (US body axes, radians).

  state   (to --send, every JSBSim step, 120 Hz): 7 little-endian f64
          phi, p, r, beta (rad, rad/s), left aileron position, rudder position (rad), sim time (s)
  command (from --listen): 2 little-endian f64
          aileron, rudder deflection from trim (rad, JSBSim's sign: aileron > 0 rolls right,
          rudder > 0 yaws nose left)

The conversion to the roll paper's axes (r -> -omega_y, surfaces negated) is the deployment's,
in the gateway's datagram layout (config/hil-jsbsim.toml): one documented place. What stays
here is JSBSim's own flight-control input: a deflection becomes a normalised command by the
full deflection the FCS gives at command 1, measured at start as `skybus aircraft from-jsbsim`
does.

usage: bridge.py --aircraft FILE.toml --listen HOST:PORT --send HOST:PORT [--duration S]
The aircraft file's `meta.source` (jsbsim:MODEL:ALTft:KTSkt) names the model and trim point.
"""

import argparse
import math
import signal
import socket
import struct
import sys
import time
import tomllib

import jsbsim

from jsbsim_trim import trimmed

STATE = struct.Struct("<7d")
COMMAND = struct.Struct("<2d")


def addr(text):
    host, port = text.rsplit(":", 1)
    return host, int(port)


def full_deflection(model, altitude_ft, speed_kts, cmd, pos):
    """As derive.py measures it: the deflection within 50 ms of a command step to 1."""
    fdm = trimmed(model, altitude_ft, speed_kts)
    start = fdm[pos]
    fdm[cmd] = 1.0
    full = 0.0
    for _ in range(max(1, int(0.05 / fdm.get_delta_t()))):
        fdm.run()
        full = max(full, abs(fdm[pos] - start))
    return full


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--aircraft", required=True)
    ap.add_argument("--listen", required=True)
    ap.add_argument("--send", required=True)
    ap.add_argument("--duration", type=float, default=3600.0)
    a = ap.parse_args()
    with open(a.aircraft, "rb") as f:
        source = tomllib.load(f)["meta"].get("source", "")
    parts = source.split(":")
    if len(parts) != 4 or parts[0] != "jsbsim":
        sys.exit(f"bridge: {a.aircraft}: meta.source `{source}` is not jsbsim:MODEL:ALTft:KTSkt "
                 "(derive the file with `skybus aircraft from-jsbsim`)")
    model, alt, kts = parts[1], float(parts[2].removesuffix("ft")), float(parts[3].removesuffix("kt"))
    da_full = full_deflection(model, alt, kts, "fcs/aileron-cmd-norm", "fcs/left-aileron-pos-rad")
    dr_full = full_deflection(model, alt, kts, "fcs/rudder-cmd-norm", "fcs/rudder-pos-rad")
    fdm = trimmed(model, alt, kts)
    da_trim, dr_trim = fdm["fcs/aileron-cmd-norm"], fdm["fcs/rudder-cmd-norm"]
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(addr(a.listen))
    rx.setblocking(False)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    to = addr(a.send)
    running = [True]
    signal.signal(signal.SIGTERM, lambda *_: running.__setitem__(0, False))
    dt = fdm.get_delta_t()
    da = dr = 0.0
    steps = commands = bad = 0
    start = time.monotonic()
    print(f"bridge: JSBSim {jsbsim.__version__} {model} trimmed at {alt} ft, {kts} kt; "
          f"{1 / dt:.0f} Hz; full aileron {da_full:.3f} rad, rudder {dr_full:.3f} rad", flush=True)
    while running[0] and steps * dt < a.duration:
        while True:
            try:
                data = rx.recv(256)
            except BlockingIOError:
                break
            if len(data) != COMMAND.size:
                bad += 1
                continue
            x, y = COMMAND.unpack(data)
            if math.isfinite(x) and math.isfinite(y):
                da, dr = x, y
                commands += 1
            else:
                bad += 1
        fdm["fcs/aileron-cmd-norm"] = max(-1.0, min(1.0, da_trim + da / da_full))
        fdm["fcs/rudder-cmd-norm"] = max(-1.0, min(1.0, dr_trim + dr / dr_full))
        fdm.run()
        steps += 1
        tx.sendto(STATE.pack(fdm["attitude/phi-rad"], fdm["velocities/p-rad_sec"],
                             fdm["velocities/r-rad_sec"], fdm["aero/beta-rad"],
                             fdm["fcs/left-aileron-pos-rad"], fdm["fcs/rudder-pos-rad"],
                             fdm.get_sim_time()), to)
        # Real time: step k is due at start + k·dt (absolute, so the rate does not drift).
        delay = start + steps * dt - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    print(f"bridge: {steps} steps ({steps * dt:.2f} s simulated in {time.monotonic() - start:.2f} s), "
          f"{commands} commands, {bad} refused", flush=True)


if __name__ == "__main__":
    main()
