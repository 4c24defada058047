"""CPU time of a process tree, by process: where a Ray Serve run spends its cores.

    python -m service.deploy.proc_cpu snapshot PID > before.json
    ... load ...
    python -m service.deploy.proc_cpu snapshot PID > after.json
    python -m service.deploy.proc_cpu diff before.json after.json SECONDS

`diff` prints one JSON object: cores used over SECONDS by each kind of process (the Ray actor's
name, e.g. `ray::ServeReplica:imos:imos`, or the program, e.g. `raylet`, `haproxy`), summed over
the processes of that kind, largest first, and the total. Reads /proc only (Linux); processes
that started between the snapshots count from 0; those that ended are left out.
Used by service/deploy/bench_replicas.sh.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

_TICKS = os.sysconf("SC_CLK_TCK")


def _children(pid: int) -> list[int]:
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def tree(pid: int) -> list[int]:
    seen, todo = [], [pid]
    while todo:
        p = todo.pop()
        if p not in seen:
            seen.append(p)
            todo += _children(p)
    return seen


def kind(pid: int) -> str:
    """A process's kind: a Ray worker's title (ray::...), else its program's name."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return "?"
    first = argv[0].decode(errors="replace")
    if first.startswith("ray::"):
        return first.split(" ")[0]
    if Path(first).name.startswith("python") and len(argv) > 1:  # the script it runs, or -m module
        rest = [a.decode(errors="replace") for a in argv[1:] if a]
        script = next((a for a in rest if not a.startswith("-")), rest[0] if rest else first)
        if "-m" in rest and rest.index("-m") + 1 < len(rest):
            script = rest[rest.index("-m") + 1]
        return Path(script).name
    return Path(first).name


def cpu_s(pid: int) -> float | None:
    """User + system time of a process (its threads included; its children not)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / _TICKS  # utime, stime (fields 14, 15 of stat)


def snapshot(pid: int) -> dict[str, list]:
    """pid -> [kind, cpu seconds] for the tree under pid."""
    out = {}
    for p in tree(pid):
        t = cpu_s(p)
        if t is not None:
            out[str(p)] = [kind(p), t]
    return out


def diff(before: dict, after: dict, seconds: float) -> dict:
    cores: dict[str, float] = {}
    for p, (k, t1) in after.items():
        t0 = before.get(p, [k, 0.0])[1]
        cores[k] = cores.get(k, 0.0) + (t1 - t0) / seconds
    ranked = dict(sorted(((k, round(v, 3)) for k, v in cores.items()), key=lambda kv: -kv[1]))
    return {"seconds": round(seconds, 1), "total_cores": round(sum(cores.values()), 3), "cores_by_process": ranked}


def main(argv: list[str]) -> int:
    if len(argv) == 2 and argv[0] == "snapshot":
        json.dump(snapshot(int(argv[1])), sys.stdout)
        return 0
    if len(argv) == 4 and argv[0] == "diff":
        before, after = (json.loads(Path(a).read_text()) for a in argv[1:3])
        print(json.dumps(diff(before, after, float(argv[3]))))
        return 0
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
