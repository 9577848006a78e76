"""An independent Zenoh client (the `eclipse-zenoh` package): subscribes to a key a skybus
zenoh-gateway bridges, takes one sample and decodes it with nothing but the gateway's documented
frame (48-byte head: magic SKYBUSZ1, writer id, layout id, sender epoch, publish time, origin,
all little-endian u64/i64 on CLOCK_REALTIME) and the topic's layout from the sending run's
DIR/connect.json.

usage: zenoh_sample.py ENDPOINT KEY CONNECT_JSON TOPIC TIMEOUT_S

Prints one JSON object: the head and every payload field by name.
"""

import json
import struct
import sys
import threading

import zenoh

SCALARS = {
    "u8": "B", "u16": "H", "u32": "I", "u64": "Q",
    "i8": "b", "i16": "h", "i32": "i", "i64": "q",
    "f32": "f", "f64": "d",
}


def decode(layout, message):
    out = {}
    for f in layout["fields"]:
        ty = f["type"]
        if "[" in ty:
            base, n = ty[:-1].split("[")
            fmt = "<" + SCALARS[base] * int(n)
            out[f["name"]] = list(struct.unpack_from(fmt, message, f["offset"]))
        else:
            out[f["name"]] = struct.unpack_from("<" + SCALARS[ty], message, f["offset"])[0]
    return out


def main():
    endpoint, key, connect_path, topic, timeout_s = sys.argv[1:6]
    layout = json.load(open(connect_path))["topics"][topic]
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    got = []
    done = threading.Event()

    def on_sample(sample):
        if not done.is_set():
            got.append(bytes(sample.payload.to_bytes()))
            done.set()

    session = zenoh.open(conf)
    sub = session.declare_subscriber(key, on_sample)
    if not done.wait(float(timeout_s)):
        print(json.dumps({"error": f"no sample on {key} within {timeout_s} s"}))
        sys.exit(1)
    frame = got[0]
    magic = frame[:8].decode("ascii", "replace")
    writer, layout_id, epoch, publish, origin = struct.unpack_from("<QQqqq", frame, 8)
    message = frame[48:]
    print(json.dumps({
        "magic": magic,
        "writer_id": writer,
        "layout_id": layout_id,
        "epoch_realtime_ns": epoch,
        "publish_realtime_ns": publish,
        "origin_realtime_ns": origin,
        "message_bytes": len(message),
        "expected_bytes": layout["size"],
        "fields": decode(layout, message),
    }))
    sub.undeclare()
    session.close()


if __name__ == "__main__":
    main()
