#!/usr/bin/env python3
"""Compares two run folders figure by figure: every number of summary.json except timings, paths and
rank counts, and every dataset and attribute of every HDF5 file, bit for bit.

    compare_runs.py DIR_A DIR_B [--rename OLD=NEW ...] [--allow-new] [--ignore KEY ...]

--rename OLD=NEW compares A's key OLD with B's key NEW (a renamed figure); --allow-new accepts keys
that only B has (figures a change added). Exit status 0 when both runs hold the same results, 1
otherwise (each difference is printed).
Needs h5py and numpy (Debian: python3-h5py).
"""
import json
import math
import sys
from pathlib import Path

import h5py
import numpy as np

# Figures that measure the machine or the job rather than the physics.
MACHINE_KEYS = ("time_s", "times_s", "_per_second", "per_step_s", "ranks", "files", "restarted_from")
MACHINE_EXACT = {"grains_per_rank", "stage_times_per_rank_s", "slab_bounds_m", "migrations", "ghosts",
                 "rebalances", "migrations_during_run", "solver", "flow_assembly_time_s", "timers_s",
                 # Points of the per-rank triangulations summed over ranks: every rank also holds
                 # its halo, so these grow with the rank count by design.
                 "triangulation_points", "wall_vertices",
                 # Resident memory depends on the allocator and the build, not on the results.
                 "peak_rss_bytes", "peak_rss_bytes_rank0"}


def is_machine(key, extra):
    return key in MACHINE_EXACT or key in extra or any(key.endswith(s) or s in key for s in MACHINE_KEYS)


def same_value(a, b):
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def compare_json(a, b, path, out, extra, allow_new=False):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if is_machine(k, extra):
                continue
            if k not in a and allow_new:
                continue
            if k not in a or k not in b:
                out.append(f"{path}{k}: only in {'B' if k not in a else 'A'}")
                continue
            compare_json(a[k], b[k], f"{path}{k}.", out, extra)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            compare_json(x, y, f"{path}[{i}].", out, extra)
    elif not same_value(a, b):
        out.append(f"{path.rstrip('.')}: {a!r} != {b!r}")


def datasets(f):
    found = {}
    f.visititems(lambda name, obj: found.__setitem__(name, obj) if isinstance(obj, h5py.Dataset) else None)
    return found


def attrs_of(f):
    found = {"/": dict(f.attrs)}
    f.visititems(lambda name, obj: found.__setitem__(name, dict(obj.attrs)))
    return found


def compare_h5(pa, pb, out):
    with h5py.File(pa, "r") as fa, h5py.File(pb, "r") as fb:
        da, db = datasets(fa), datasets(fb)
        for name in sorted(set(da) | set(db)):
            if name not in da or name not in db:
                out.append(f"{pa.name}:{name}: only in {'B' if name not in da else 'A'}")
                continue
            x, y = da[name][()], db[name][()]
            if x.shape != y.shape or x.dtype != y.dtype:
                out.append(f"{pa.name}:{name}: shape/type {x.shape} {x.dtype} != {y.shape} {y.dtype}")
            elif x.tobytes() != y.tobytes():
                diff = np.argwhere(x.view(np.uint8).reshape(-1) != y.view(np.uint8).reshape(-1))
                out.append(f"{pa.name}:{name}: {len(diff)} bytes differ")
        aa, ab = attrs_of(fa), attrs_of(fb)
        for name in sorted(set(aa) & set(ab)):
            for k in sorted(set(aa[name]) | set(ab[name])):
                if k == "ranks":
                    continue
                va, vb = aa[name].get(k), ab[name].get(k)
                if not np.array_equal(np.asarray(va), np.asarray(vb)):
                    out.append(f"{pa.name}:{name}@{k}: {va!r} != {vb!r}")


def main():
    args = sys.argv[1:]
    extra = set()
    if "--ignore" in args:
        i = args.index("--ignore")
        extra = set(args[i + 1:])
        args = args[:i]
    renames = {}
    while "--rename" in args:
        i = args.index("--rename")
        old, new = args[i + 1].split("=", 1)
        renames[old] = new
        del args[i:i + 2]
    allow_new = "--allow-new" in args
    args = [x for x in args if x != "--allow-new"]
    if len(args) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    a, b = Path(args[0]), Path(args[1])
    out = []
    sa, sb = a / "summary.json", b / "summary.json"
    if not sa.exists() or not sb.exists():
        print(f"missing summary.json in {a if not sa.exists() else b}", file=sys.stderr)
        return 1
    ja = {renames.get(k, k): v for k, v in json.loads(sa.read_text()).items()}
    compare_json(ja, json.loads(sb.read_text()), "", out, extra, allow_new)
    for h in sorted(a.glob("*.h5")):
        if h.name == "checkpoint.h5":
            continue
        hb = b / h.name
        if not hb.exists():
            out.append(f"{h.name}: only in A")
            continue
        compare_h5(h, hb, out)
    for line in out:
        print(f"DIFF {a.name}: {line}")
    print(f"{'same' if not out else 'DIFFERENT'}: {a} vs {b} ({len(out)} differences)")
    return 0 if not out else 1


if __name__ == "__main__":
    sys.exit(main())
