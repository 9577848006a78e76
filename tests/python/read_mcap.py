"""An independent reader of a skybus recording: the `mcap` package (Foxglove's Python reader)
opens the run's MCAP file, every message is validated against its channel's JSON Schema with the
`jsonschema` package and compared, value for value, with the same sample in
DIR/record/<topic>.csv.

usage: read_mcap.py RUN_DIR [FILE.mcap]

Prints one JSON object: per topic the type name, message count, CSV row count and the number of
samples that differ from the CSV, fail their schema, or whose log_time is not their logical time.
"""

import csv
import json
import math
import sys
from pathlib import Path

import jsonschema
from mcap.reader import make_reader


def flatten(message):
    """{'header': {'seq': 1}, 'v': [1, 2]} -> {'seq': 1, 'v[0]': 1, 'v[1]': 2} (CSV columns)."""
    out = {}
    for key, value in message.items():
        if isinstance(value, dict):
            out.update(flatten(value))
        elif isinstance(value, list):
            for i, v in enumerate(value):
                out[f"{key}[{i}]"] = v
        else:
            out[key] = value
    return out


def same(text, value):
    if isinstance(value, float):
        x = float(text)
        return x == value and math.copysign(1, x) == math.copysign(1, value)
    return isinstance(value, int) and int(text) == value


def main():
    run = Path(sys.argv[1])
    path = Path(sys.argv[2]) if len(sys.argv) > 2 else run / "record.mcap"
    topics, validators, rows = {}, {}, {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            t = channel.topic
            if t not in topics:
                assert schema.encoding == "jsonschema", schema.encoding
                assert channel.message_encoding == "json", channel.message_encoding
                s = json.loads(schema.data)
                jsonschema.Draft202012Validator.check_schema(s)
                validators[t] = jsonschema.Draft202012Validator(s)
                with open(run / "record" / f"{t}.csv", newline="") as c:
                    rows[t] = list(csv.DictReader(c))
                topics[t] = {"type_name": schema.name, "schema_title": s.get("title"),
                             "messages": 0, "csv_rows": len(rows[t]), "mismatches": 0,
                             "invalid": 0}
            entry = topics[t]
            i = entry["messages"]
            entry["messages"] += 1
            m = json.loads(message.data)
            if not validators[t].is_valid(m):
                entry["invalid"] += 1
            if i >= len(rows[t]) or message.log_time != m["header"]["logical_ns"]:
                entry["mismatches"] += 1
                continue
            row = rows[t][i]
            flat = flatten(m)
            if set(flat) - {"reserved"} - set(row) or any(
                    not same(row[k], v) for k, v in flat.items() if k in row):
                entry["mismatches"] += 1
    print(json.dumps({"topics": topics}))


if __name__ == "__main__":
    main()
