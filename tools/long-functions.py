#!/usr/bin/env python3
"""Lists the functions outside tests longer than a limit (default 80 lines), longest first, and
exits 1 if there is one: the project keeps functions short enough to read as steps (.ci/run runs
it). A function is counted from its `fn` line to the closing brace at its own indentation, as
rustfmt lays code out; everything after a file's `#[cfg(test)]`, and every file under tests/ or
named tests.rs, is a test.

    python3 tools/long-functions.py [LIMIT]
"""
import re
import subprocess
import sys

FN = re.compile(r'^(\s*)(pub(\([a-z:]+\))?\s+)?(async\s+)?(const\s+)?(unsafe\s+)?(extern\s+"C"\s+)?fn\s+(\w+)')


def long_functions(limit):
    files = subprocess.check_output(['git', 'ls-files', '*.rs'], text=True).split()
    found = []
    for path in files:
        if path.startswith('tests/') or '/tests/' in path or path.endswith('tests.rs'):
            continue
        with open(path, encoding='utf-8') as f:
            lines = f.read().split('\n')
        i = 0
        while i < len(lines):
            if re.match(r'\s*#\[cfg\(test\)\]', lines[i]):
                break
            m = FN.match(lines[i])
            if m and not lines[i].rstrip().endswith(';'):
                indent = len(m.group(1))
                j = i
                while j < len(lines) and '{' not in lines[j]:
                    j += 1
                k = j + 1
                while k < len(lines) and not (
                    lines[k].startswith(' ' * indent + '}')
                    and (len(lines[k]) == indent + 1 or lines[k][indent + 1] in ' ;)')
                ):
                    k += 1
                n = k - i + 1
                if n > limit:
                    found.append((n, path, i + 1, m.group(8)))
                i = k
            i += 1
    return sorted(found, reverse=True)


if __name__ == '__main__':
    limit = int(sys.argv[1]) if len(sys.argv) > 1 else 80
    found = long_functions(limit)
    for n, path, line, name in found:
        print(f'{path}:{line}: fn {name} is {n} lines (limit {limit})')
    if found:
        sys.exit(1)
    print(f'no function outside tests is over {limit} lines')
