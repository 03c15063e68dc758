"""Steady state of a running distributed lockstep run, for scripts/bench.sh.

  python3 steady.py STATUS_FILE LAUNCHER_PID WARM_STEPS WINDOW_S [perf]

Waits (at most 300 s) until the run's world has made WARM_STEPS steps (its status file,
rewritten about every 50 ms: "<step> <time> running|finished"), then measures over
WINDOW_S wall seconds the steps made, and the CPU seconds and context switches of the
launcher and every process below it (from /proc); with "perf", also the
syscalls of the whole machine over the window (perf stat -a). Prints one JSON object:
the figures, or {"error": ...} when the run ended or never got there.
"""
import json
import os
import subprocess
import sys
import time

TICK = os.sysconf("SC_CLK_TCK")


def step(path):
    try:
        return int(open(path).read().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def alive(pid):
    try:
        state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def tree(root):
    """The pids of `root` and every process below it."""
    parent = {}
    for p in os.listdir("/proc"):
        if p.isdigit():
            try:
                parent[int(p)] = int(open(f"/proc/{p}/stat").read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                pass
    found, todo = set(), [root]
    while todo:
        p = todo.pop()
        found.add(p)
        todo.extend(c for c, pp in parent.items() if pp == p and c not in found)
    return found


def usage(root):
    """CPU seconds (a process's own, of its threads dead or alive) and context switches
    (every live thread's) of the tree below `root`."""
    cpu = switches = 0.0
    for pid in tree(root):
        try:
            fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
            cpu += (int(fields[11]) + int(fields[12])) / TICK
            tasks = os.listdir(f"/proc/{pid}/task")
        except (OSError, ValueError, IndexError):
            continue
        for tid in tasks:
            try:
                for line in open(f"/proc/{pid}/task/{tid}/status"):
                    if line.startswith(("voluntary_ctxt_switches", "nonvoluntary_ctxt_switches")):
                        switches += int(line.split()[1])
            except (OSError, ValueError, IndexError):
                pass
    return cpu, switches


def main():
    status, pid, warm, window = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
    perf = len(sys.argv) > 5 and sys.argv[5] == "perf"
    which = f"run {pid} ({status})"
    deadline = time.monotonic() + 300
    while (step(status) or 0) < warm:
        if not alive(pid):
            return {"error": f"{which} ended before its steady state ({warm} steps)"}
        if time.monotonic() > deadline:
            return {"error": f"{which}: no {warm} steps within 300 s"}
        time.sleep(0.2)
    s1, t1, (c1, x1) = step(status), time.monotonic(), usage(pid)
    syscalls = None
    if perf:
        try:
            out = subprocess.run(["perf", "stat", "-a", "-x,", "-e", "raw_syscalls:sys_enter", "sleep", str(window)], capture_output=True, text=True, timeout=window + 30)
        except subprocess.TimeoutExpired:
            return {"error": f"{which}: perf stat did not end within {window + 30:.0f} s"}
        for line in out.stderr.splitlines():
            f = line.split(",")
            if len(f) > 2 and f[2] == "raw_syscalls:sys_enter" and f[0].isdigit():
                syscalls = int(f[0])
    else:
        time.sleep(window)
    s2, t2, (c2, x2) = step(status), time.monotonic(), usage(pid)
    if not alive(pid):
        return {"error": f"{which} ended within the {window:.0f} s window"}
    steps = s2 - s1
    if steps <= 0:
        return {"error": f"{which}: no step within the {window:.0f} s window"}
    return {
        "steps": steps,
        "seconds": t2 - t1,
        "steps_per_s": steps / (t2 - t1),
        "cpu_s_per_step": (c2 - c1) / steps,
        "context_switches_per_step": (x2 - x1) / steps,
        "syscalls_per_step": None if syscalls is None else syscalls / steps,
    }


print(json.dumps(main()))
