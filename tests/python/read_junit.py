"""Reads a JUnit XML file with junitparser (a reader nobody here wrote) and prints what it
found as one JSON object: the totals and every test case with its result."""
import json
import sys

from junitparser import JUnitXml, Failure, Skipped

xml = JUnitXml.fromfile(sys.argv[1])
out = {"tests": 0, "failures": 0, "skipped": 0, "cases": []}
for suite in xml:
    out["tests"] += suite.tests
    out["failures"] += suite.failures
    out["skipped"] += suite.skipped
    for case in suite:
        result, message = "pass", ""
        for r in case.result:
            if isinstance(r, Failure):
                result, message = "failure", r.message
            elif isinstance(r, Skipped):
                result, message = "skipped", r.message
        out["cases"].append(
            {"classname": case.classname, "name": case.name, "result": result, "message": message}
        )
print(json.dumps(out))
