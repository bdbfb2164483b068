"""Run smlc-rover's soak in this process with a thread sampling where the rig's memory goes.

    taskset -c 0 python tools/soak_memory_probe.py HOURS OUT.jsonl [--minutes] [--every S]
        [--trim-at FRACTION] [--stall-at SIM_S --stall-for WALL_S] [--tracemalloc FRAMES]
        [--mallocstats]

Each line of OUT: wall and simulated time, RSS, smaps_rollup, RSS by mapping class
([heap], anonymous, each file), glibc's mallinfo2 (all arenas), Python's allocated blocks,
the gc-tracked objects by type (change since the first minute), the thread count; tagged
lines around a malloc_trim(0) (--trim-at) or a stalled drain (--stall-at), and tracemalloc
diffs with --tracemalloc (slow: about 20x). docs/hardening.md, "Where the rig's memory goes".
"""

from __future__ import annotations

import argparse
import collections
import ctypes
import gc
import json
import os
import sys
import threading
import time
import tracemalloc

libc = ctypes.CDLL("libc.so.6")


class MallInfo2(ctypes.Structure):
    _fields_ = [
        (n, ctypes.c_size_t)
        for n in (
            "arena",
            "ordblks",
            "smblks",
            "hblks",
            "hblkhd",
            "usmblks",
            "fsmblks",
            "uordblks",
            "fordblks",
            "keepcost",
        )
    ]


libc.mallinfo2.restype = MallInfo2


def mallinfo() -> dict[str, int]:
    m = libc.mallinfo2()
    return {name: getattr(m, name) for name, _ in MallInfo2._fields_}


def rollup() -> dict[str, int]:
    out = {}
    with open("/proc/self/smaps_rollup") as fh:
        for line in fh:
            parts = line.split()
            if len(parts) == 3 and parts[2] == "kB":
                out[parts[0].rstrip(":")] = int(parts[1])
    return out


def mappings() -> dict[str, dict[str, int]]:
    """RSS [kB] by class: [heap], [stack], anonymous (by reserved size), file-backed (by name)."""
    classes: dict[str, dict[str, int]] = collections.defaultdict(lambda: {"n": 0, "rss": 0, "size": 0})
    cur = None
    with open("/proc/self/smaps") as fh:
        for line in fh:
            first = line.split(None, 1)[0]
            if "-" in first and not first.endswith(":"):
                parts = line.split()
                lo, hi = (int(x, 16) for x in parts[0].split("-"))
                name = parts[5] if len(parts) > 5 else ""
                size_kb = (hi - lo) // 1024
                if name.startswith("["):
                    key = name
                elif name:
                    key = "file:" + os.path.basename(name)
                else:
                    key = "anon"
                cur = classes[key]
                cur["n"] += 1
                cur["size"] += size_kb
            elif first == "Rss:" and cur is not None:
                cur["rss"] += int(line.split()[1])
    return dict(classes)


def anon_detail() -> list[tuple[str, int, int]]:
    """Each anonymous mapping: (start, size kB, rss kB)."""
    out = []
    cur = None
    with open("/proc/self/smaps") as fh:
        for line in fh:
            first = line.split(None, 1)[0]
            if "-" in first and not first.endswith(":"):
                parts = line.split()
                lo, hi = (int(x, 16) for x in parts[0].split("-"))
                cur = None
                if len(parts) <= 5:
                    cur = [parts[0].split("-")[0], (hi - lo) // 1024, 0]
                    out.append(cur)
            elif first == "Rss:" and cur is not None:
                cur[2] = int(line.split()[1])
    return [tuple(x) for x in out]


def pymalloc_stats() -> dict[str, str]:
    """The summary lines of sys._debugmallocstats() (it writes to fd 2)."""
    import tempfile

    with tempfile.TemporaryFile(mode="w+") as tmp:
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(tmp.fileno(), 2)
        try:
            sys._debugmallocstats()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        text = tmp.read()
    out = {}
    keep = False
    for line in text.splitlines():
        if "arenas allocated total" in line:
            keep = True
        if keep and "=" in line:
            key, _, value = line.partition("=")
            out[key.strip("# ").strip()] = int(value.strip().replace(",", ""))
        if line.startswith("Total"):
            break
    return out


def gc_types() -> collections.Counter[str]:
    return collections.Counter(type(o).__name__ for o in gc.get_objects())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("hours", type=float)
    ap.add_argument("out")
    ap.add_argument("--tracemalloc", type=int, default=0, help="frames (0: off)")
    ap.add_argument(
        "--trim-at", type=float, default=None, help="call malloc_trim(0) once at this fraction of the run"
    )
    ap.add_argument("--mallocstats", action="store_true")
    ap.add_argument("--every", type=float, default=20.0)
    ap.add_argument("--minutes", action="store_true", help="hours is minutes")
    ap.add_argument("--stall-at", type=float, default=None, help="simulated s: the drain stalls once")
    ap.add_argument("--stall-for", type=float, default=20.0, help="wall s of the stall")
    args = ap.parse_args()
    hours = args.hours / 60 if args.minutes else args.hours
    if args.tracemalloc:
        tracemalloc.start(args.tracemalloc)

    from smlc_rover.rig import soak

    state = {"stats": None}
    original = soak.SoakStats

    class Watched(original):  # capture the stats object to read the simulated time
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            state["stats"] = self

    soak.SoakStats = Watched
    if args.stall_at is not None:
        take = soak.TruthTap.take
        stalled = []

        def stalling_take(self):
            stats = state["stats"]
            if not stalled and stats is not None and stats.latest_time >= args.stall_at:
                stalled.append(True)
                record("stall start")
                time.sleep(args.stall_for)
                record("stall end (before the drain)")
            return take(self)

        soak.TruthTap.take = stalling_take
    out = open(args.out, "w")
    stop = threading.Event()
    t0 = time.monotonic()
    base_types: collections.Counter[str] | None = None
    snaps: list[tuple[float, tracemalloc.Snapshot]] = []
    trimmed = False

    def record(tag: str = "") -> None:
        nonlocal base_types
        stats = state["stats"]
        sim = stats.latest_time if stats is not None else None
        types = gc_types()
        if base_types is None and sim is not None and sim > 60:
            base_types = types
        diff = {}
        if base_types is not None:
            d = types.copy()
            d.subtract(base_types)
            diff = dict(sorted(d.items(), key=lambda kv: -abs(kv[1]))[:12])
        row = {
            "tag": tag,
            "wall": time.monotonic() - t0,
            "sim": sim,
            "rss_kb": rollup().get("Rss"),
            "rollup": rollup(),
            "maps": mappings(),
            "mallinfo": mallinfo(),
            "py_blocks": sys.getallocatedblocks(),
            "gc_total": sum(types.values()),
            "gc_diff": diff,
            "threads": len(os.listdir("/proc/self/task")),
        }
        if args.tracemalloc:
            row["traced"] = tracemalloc.get_traced_memory()
        if tag and args.mallocstats:
            row["pymalloc"] = pymalloc_stats()
        out.write(json.dumps(row) + "\n")
        out.flush()

    def loop() -> None:
        nonlocal trimmed
        last_snap = -1e9
        while not stop.wait(args.every):
            record()
            stats = state["stats"]
            sim = stats.latest_time if stats is not None else 0.0
            if args.trim_at is not None and not trimmed and sim >= args.trim_at * hours * 3600:
                before = rollup()["Rss"]
                t = time.monotonic()
                r = libc.malloc_trim(0)
                record(f"trim(ret={r}, {time.monotonic() - t:.3f}s) before {before} kB")
                trimmed = True
            if args.tracemalloc and time.monotonic() - last_snap > 240 and sim > 300:
                last_snap = time.monotonic()
                snaps.append((sim, tracemalloc.take_snapshot()))
                if len(snaps) >= 2:
                    first_sim, first = snaps[0]
                    stats_ = snaps[-1][1].compare_to(first, "traceback")
                    lines = []
                    for s in stats_[:8]:
                        lines.append(
                            {
                                "size_diff": s.size_diff,
                                "count_diff": s.count_diff,
                                "tb": [f"{f.filename}:{f.lineno}" for f in s.traceback],
                            }
                        )
                    out.write(
                        json.dumps({"tag": "tracemalloc", "from_sim": first_sim, "to_sim": sim, "top": lines})
                        + "\n"
                    )
                    out.flush()

    sampler = threading.Thread(target=loop, daemon=True)
    sampler.start()
    report = soak.run_soak(hours, interval=min(3600.0, hours * 3600 / 2))
    stop.set()
    sampler.join()
    record("end (sessions closed)")
    anon = anon_detail()
    out.write(json.dumps({"tag": "anon_end", "anon": sorted(anon, key=lambda x: -x[2])[:40]}) + "\n")
    r = libc.malloc_trim(0)
    record(f"after final trim ret={r}")
    out.write(
        json.dumps(
            {
                "tag": "report",
                "memory": report["memory"],
                "rows": [
                    {k: row.get(k) for k in ("to_s", "rss_rig_mb", "rss_sitl_mb", "wall_s")}
                    for row in report["rows"]
                ],
                "failures": report["failures"],
                "totals": {
                    k: report["totals"].get(k)
                    for k in ("samples", "telemetry_dropped", "telemetry_missed", "realtime_factor")
                },
            }
        )
        + "\n"
    )
    out.close()
    os._exit(0)


if __name__ == "__main__":
    main()
