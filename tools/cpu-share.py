#!/usr/bin/env python3
"""Where a skybus run's CPU goes: the launcher's threads (platform monitors, recorder, the
supervisor) against the services, from /proc/<pid>/task/*/stat (utime + stime, in clock ticks)
over a window in the middle of a run.

    python3 tools/cpu-share.py [--binary target/release/skybus] [--window 4] [-- RUN ARGS...]

It runs `skybus run --quiet --duration WINDOW+6 --set exec.keep_awake=false --out DIR` (plus
RUN ARGS, e.g. a deployment file or more --set), samples every thread of the launcher and of
its children 3 s in and WINDOW s later, and prints the ticks per thread name and the platform
monitor's share of the whole deployment's CPU (issue 24's goal: at most 10 %).
"""
import argparse, os, subprocess, sys, tempfile, time


def threads_of(root_pid):
    """{(pid, tid, name): utime + stime} for the launcher and its direct children."""
    pids = [root_pid]
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                st = open(f"/proc/{d}/stat").read()
                if int(st.rsplit(")", 1)[1].split()[1]) == root_pid:
                    pids.append(int(d))
            except OSError:
                pass
    out = {}
    for pid in pids:
        try:
            for t in os.listdir(f"/proc/{pid}/task"):
                st = open(f"/proc/{pid}/task/{t}/stat").read()
                name = st[st.index("(") + 1 : st.rindex(")")]
                f = st.rsplit(")", 1)[1].split()
                out[(pid, int(t), name)] = int(f[11]) + int(f[12])
        except OSError:
            pass
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--binary", default="target/release/skybus")
    ap.add_argument("--window", type=float, default=4.0)
    ap.add_argument("run_args", nargs="*")
    a = ap.parse_args()
    out = tempfile.mkdtemp(prefix="skybus-cpu-share-")
    cmd = [a.binary, "run", "--quiet", "--duration", str(a.window + 6),
           "--set", "exec.keep_awake=false", "--out", out] + a.run_args
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(3)
    before = threads_of(p.pid)
    time.sleep(a.window)
    after = threads_of(p.pid)
    if p.wait() != 0:
        sys.exit(f"skybus run failed: {' '.join(cmd)}")
    launcher, services = {}, 0
    for k, v in after.items():
        d = v - before.get(k, v)
        if k[0] == p.pid:
            launcher[k[2]] = launcher.get(k[2], 0) + d
        else:
            services += d
    monitor = sum(v for n, v in launcher.items() if n.startswith("monitor"))
    total = sum(launcher.values()) + services
    hz = os.sysconf("SC_CLK_TCK")
    print(f"{a.window:.0f} s, ticks of 1/{hz} s: launcher {launcher}, services {services}")
    print(f"platform monitor: {monitor} of {total} ticks, {100 * monitor / max(total, 1):.1f} % "
          f"of the deployment's CPU ({100 * monitor / hz / a.window:.1f} % of one CPU)")


if __name__ == "__main__":
    main()
