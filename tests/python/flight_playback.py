"""Flight-test instrumentation outside skybus: plays a longitudinal flight test into the
identifier through the iceoryx2 Python binding, knowing nothing but DIR/connect.json and the
aircraft's model file.

usage: flight_playback.py CONNECT_JSON TOPIC MODEL_TOML SEED

The flight test is simulated here, independently of skybus: the model file's four-state
longitudinal matrix with its [truth] elements, its elevator manoeuvres (3-2-1-1 and doublets),
classic RK4 on x' = A x + b u with the input held over each sample, and white measurement noise
of the model's sigma from Python's own generator (random.Random(SEED).gauss). It first sends one
frame with a NaN speed (to be refused), then the whole test in frames of 32 samples, 50 frames a
second, with no truth (as real flight-test data), and prints one JSON object with what it sent.
"""

import json
import math
import random
import sys
import time
import tomllib

import iceoryx2 as iox2

from command_bank import open_service
from read_topic import payload_type

FRAME = 32


def matrix(known, u):
    a11, a12, a14, a21 = known["a11"], known["a12"], known["a14"], known["a21"]
    return [
        [a11, a12, 0.0, a14],
        [a21, 0.0, 0.0, u["u24"]],
        [u["u31"], 0.0, u["u33"], u["u34"]],
        [-a21, 0.0, 1.0, -u["u24"]],
    ]


def excitation(manoeuvres, t):
    patterns = {"3211": [(3, 1), (2, -1), (1, 1), (1, -1)], "doublet": [(1, 1), (1, -1)]}
    total = 0.0
    for m in manoeuvres:
        t0 = m["start_s"]
        for length, sign in patterns[m["kind"]]:
            t1 = t0 + length * m["step_s"]
            if t0 <= t < t1:
                total += sign * math.radians(m["amplitude_deg"])
            t0 = t1
    return total


def flight_test(model, seed):
    """The measured record: (t, [dV, dtheta, dq, dalpha], elevator) per sample."""
    a = matrix(model["known"], model["truth"])
    b = model["known"]["b"]
    sim = model["simulation"]
    sigma = model["noise"]["sigma"]
    dt, n = sim["dt_s"], round(sim["duration_s"] / sim["dt_s"]) + 1
    h = dt / sim["substeps"]
    rng = random.Random(seed)

    def f(x, u):
        return [sum(a[i][j] * x[j] for j in range(4)) + b[i] * u for i in range(4)]

    x = [0.0] * 4
    for k in range(n):
        t = k * dt
        u = excitation(sim["excitation"], t)
        yield t, [x[j] + sigma[j] * rng.gauss(0.0, 1.0) for j in range(4)], u
        for _ in range(sim["substeps"]):
            k1 = f(x, u)
            k2 = f([x[i] + 0.5 * h * k1[i] for i in range(4)], u)
            k3 = f([x[i] + 0.5 * h * k2[i] for i in range(4)], u)
            k4 = f([x[i] + h * k3[i] for i in range(4)], u)
            x = [x[i] + h / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(4)]


def main():
    connect_path, topic_name, model_path, seed = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
    connect = json.load(open(connect_path))
    topic = connect["topics"][topic_name]
    Payload = payload_type(topic)
    model = tomllib.load(open(model_path, "rb"))
    samples = list(flight_test(model, seed))
    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    config = iox2.config.from_file(iox2.FilePath.new(connect["iceoryx2_config"]))
    node = iox2.NodeBuilder.new().config(config).create(iox2.ServiceType.Ipc)
    publisher = open_service(node, topic, Payload).publisher_builder().create()
    seq = 0

    def send(chunk, nan=False):
        nonlocal seq
        p = Payload()
        p.header__seq = seq
        p.t0_s = chunk[0][0]
        p.dt_s = model["simulation"]["dt_s"]
        for i, (_, x, u) in enumerate(chunk):
            p.speed_m_s[i], p.path_angle_rad[i], p.pitch_rate_rad_s[i], p.alpha_rad[i] = x
            p.elevator_rad[i] = u
        if nan:
            p.speed_m_s[0] = float("nan")
        p.count = len(chunk)
        p.has_truth = 0
        publisher.send_copy(p)
        seq += 1

    send(samples[:FRAME], nan=True)
    time.sleep(0.3)
    frames = 0
    for k in range(0, len(samples), FRAME):
        send(samples[k:k + FRAME])
        frames += 1
        time.sleep(0.02)
    print(json.dumps({"topic": topic_name, "bad_sent": 1, "frames_sent": frames, "samples": len(samples)}))


if __name__ == "__main__":
    main()
