"""Detector electronics outside skybus: publishes the sun sensor's pyro-detector signals through
the iceoryx2 Python binding, knowing nothing but DIR/connect.json and the detector layout file.

usage: sun_detectors.py CONNECT_JSON TOPIC SECONDS LAYOUT_TOML

The sun direction turns slowly about the body y axis; each detector's signal is the cosine law
of the sun-sensor paper, u_i/u_m = max(0, n_i . e), computed here from the layout's normals,
with no noise. It first sends one sample with a NaN signal (to be refused), then 20 samples a
second for SECONDS, and prints one JSON object with what it sent, including the direction of
every sample, keyed by its sequence number.
"""

import json
import math
import sys
import time
import tomllib

import iceoryx2 as iox2

from command_bank import open_service
from read_topic import payload_type


def direction(t):
    e = (0.3, 0.9, -0.2)
    n = math.sqrt(sum(v * v for v in e))
    e = [v / n for v in e]
    s, c = math.sin(0.05 * t), math.cos(0.05 * t)
    return [c * e[0] + s * e[2], e[1], -s * e[0] + c * e[2]]


def main():
    connect_path, topic_name, seconds, layout_path = sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4]
    connect = json.load(open(connect_path))
    topic = connect["topics"][topic_name]
    Payload = payload_type(topic)
    normals = []
    for d in tomllib.load(open(layout_path, "rb"))["detector"]:
        n = math.sqrt(sum(v * v for v in d["normal"]))
        normals.append([v / n for v in d["normal"]])
    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    config = iox2.config.from_file(iox2.FilePath.new(connect["iceoryx2_config"]))
    node = iox2.NodeBuilder.new().config(config).create(iox2.ServiceType.Ipc)
    publisher = open_service(node, topic, Payload).publisher_builder().create()
    seq = 0

    def send(e, signals):
        nonlocal seq
        p = Payload()
        p.header__seq = seq
        p.signals[: len(signals)] = signals
        p.count = len(signals)
        p.has_truth = 1  # the rig knows the direction it simulates: score against it
        p.true_direction[:] = e
        publisher.send_copy(p)
        seq += 1

    e = direction(0.0)
    send(e, [float("nan")] + [max(0.0, sum(a * b for a, b in zip(n, e))) for n in normals[1:]])
    time.sleep(0.3)
    t0 = time.monotonic()
    sent = 0
    while time.monotonic() - t0 < seconds:
        e = direction(time.monotonic() - t0)
        send(e, [max(0.0, sum(a * b for a, b in zip(n, e))) for n in normals])
        sent += 1
        time.sleep(0.05)
    print(json.dumps({"topic": topic_name, "bad_sent": 1, "good_sent": sent, "detectors": len(normals)}))


if __name__ == "__main__":
    main()
