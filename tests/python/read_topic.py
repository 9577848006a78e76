"""A foreign participant: reads one topic of a running skybus deployment through the iceoryx2
Python binding, knowing nothing but DIR/connect.json.

usage: read_topic.py CONNECT_JSON TOPIC SECONDS

The payload type is built from the layout in connect.json (a ctypes.Structure whose fields are
the flattened fields, with the topic's type name), so nothing here is specific to a message.
Prints one JSON object: samples received, the first and last sample decoded by field name, and
whether every sample's logical time moved forward.
"""

import ctypes
import json
import struct
import sys
import time

import iceoryx2 as iox2

SCALARS = {
    "u8": ctypes.c_uint8, "u16": ctypes.c_uint16, "u32": ctypes.c_uint32, "u64": ctypes.c_uint64,
    "i8": ctypes.c_int8, "i16": ctypes.c_int16, "i32": ctypes.c_int32, "i64": ctypes.c_int64,
    "f32": ctypes.c_float, "f64": ctypes.c_double,
}


def ctype_of(type_text):
    if "[" in type_text:
        head, n = type_text[:-1].split("[")
        return SCALARS[head] * int(n)
    return SCALARS[type_text]


def payload_type(topic):
    fields = [(f["name"].replace(".", "__"), ctype_of(f["type"])) for f in topic["fields"]]
    type_name = topic["type_name"]

    class Payload(ctypes.Structure):
        _fields_ = fields

        @staticmethod
        def type_name():
            return type_name

    assert ctypes.sizeof(Payload) == topic["size"], (ctypes.sizeof(Payload), topic["size"])
    assert ctypes.alignment(Payload) == topic["align"]
    for f in topic["fields"]:
        assert getattr(Payload, f["name"].replace(".", "__")).offset == f["offset"], f
    return Payload


def decode(p, topic):
    """Field name -> value; f64 fields also as "NAME#bits" (the IEEE-754 bits, exact in JSON)."""
    out = {}
    for f in topic["fields"]:
        v = getattr(p, f["name"].replace(".", "__"))
        out[f["name"]] = list(v) if "[" in f["type"] else v
        if f["type"] == "f64":
            out[f["name"] + "#bits"] = struct.unpack("<Q", struct.pack("<d", v))[0]
    return out


def main():
    connect_path, topic_name, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
    connect = json.load(open(connect_path))
    topic = connect["topics"][topic_name]
    Payload = payload_type(topic)
    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    config = iox2.config.from_file(iox2.FilePath.new(connect["iceoryx2_config"]))
    node = iox2.NodeBuilder.new().config(config).create(iox2.ServiceType.Ipc)
    service = (
        node.service_builder(iox2.ServiceName.new(topic["service_name"]))
        .publish_subscribe(Payload)
        .open()
    )
    subscriber = service.subscriber_builder().create()
    first = last = None
    count = 0
    monotonic = True
    previous = -1
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        sample = subscriber.receive()
        if sample is None:
            time.sleep(0.0005)
            continue
        p = sample.payload().contents
        d = decode(p, topic)
        if d["header.logical_ns"] <= previous:
            monotonic = False
        previous = d["header.logical_ns"]
        first = first or d
        last = d
        count += 1
    print(json.dumps({"topic": topic_name, "type_name": topic["type_name"], "received": count,
                      "logical_time_increasing": monotonic, "first": first, "last": last}))


if __name__ == "__main__":
    main()
