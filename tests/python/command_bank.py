"""A foreign writer: an operator console that commands the roll autopilot's bank angle through
the iceoryx2 Python binding, knowing nothing but DIR/connect.json.

usage: command_bank.py CONNECT_JSON TOPIC BANK_DEG SECONDS

It fills only the payload (the field whose name contains "bank", in radians) and header.seq; the
consuming task stamps logical time. To show that bad input is refused, it first sends one NaN
and one out-of-range command (80 deg), then BANK_DEG at 20 Hz for SECONDS. Prints one JSON
object with what it sent.
"""

import ctypes
import json
import math
import sys
import time

import iceoryx2 as iox2

from read_topic import payload_type


def open_service(node, topic, Payload, timeout_s=30.0):
    """The consuming task creates the service when it starts; wait for it."""
    end = time.monotonic() + timeout_s
    while True:
        try:
            return (
                node.service_builder(iox2.ServiceName.new(topic["service_name"]))
                .publish_subscribe(Payload)
                .open()
            )
        except Exception:
            if time.monotonic() > end:
                raise
            time.sleep(0.05)


def main():
    connect_path, topic_name = sys.argv[1], sys.argv[2]
    bank_deg, seconds = float(sys.argv[3]), float(sys.argv[4])
    connect = json.load(open(connect_path))
    topic = connect["topics"][topic_name]
    Payload = payload_type(topic)
    field = next(f["name"] for f in topic["fields"] if "bank" in f["name"] and f["type"] == "f64")
    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    config = iox2.config.from_file(iox2.FilePath.new(connect["iceoryx2_config"]))
    node = iox2.NodeBuilder.new().config(config).create(iox2.ServiceType.Ipc)
    service = open_service(node, topic, Payload)
    publisher = service.publisher_builder().create()
    seq = 0

    def send(value_rad):
        nonlocal seq
        p = Payload()
        p.header__seq = seq
        setattr(p, field, value_rad)
        publisher.send_copy(p)
        seq += 1

    for bad in (float("nan"), math.radians(80.0)):
        send(bad)
        time.sleep(0.2)
    end = time.monotonic() + seconds
    sent = 0
    while time.monotonic() < end:
        send(math.radians(bank_deg))
        sent += 1
        time.sleep(0.05)
    print(json.dumps({"topic": topic_name, "field": field, "bad_sent": 2, "good_sent": sent,
                      "bank_rad": math.radians(bank_deg)}))


if __name__ == "__main__":
    main()
