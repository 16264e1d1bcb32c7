#!/usr/bin/env python3
"""Errors against wall time of the runs of jobs/work-precision.sh (issue 13).

    /usr/bin/python3 jobs/work_precision.py OUT_DIR

Reads OUT_DIR/base/run4 (the case's defaults), OUT_DIR/reference (every control at its tightest)
and OUT_DIR/<control>-<value>; prints a Markdown table of wall time and errors against the
reference (final absorption ratio, Sw against absorption as an RMS over the common range, bed
height against absorption as a relative RMS, the water balance) and draws the errors against
wall time, log-log, a curve per control, into OUT_DIR/work-precision.png. Needs h5py, numpy and
matplotlib (Debian python3-h5py, python3-matplotlib).
"""
import json
import pathlib
import sys

import h5py
import numpy as np

CONTROLS = {
    "saturation-change bound": ["ds-0.2", "ds-0.1", "base", "ds-0.02", "ds-0.01"],
    "AMG (Newton) tolerance": ["tol-1e-4", "tol-1e-5", "base", "tol-1e-8", "tol-1e-10"],
    "DEM time-step safety": ["dem-0.3", "base", "dem-0.1", "dem-0.05", "dem-0.025"],
    "reference step rule": ["ds-reference"],
}


def load(d):
    s = json.loads((d / "summary.json").read_text())
    h5 = next(p for p in d.glob("*.h5") if p.name != "checkpoint.h5")
    with h5py.File(h5, "r") as f:
        g = f["coupled_series"]
        series = {k: g[k][()] for k in ("absorption_ratio", "saturation", "bed_height")}
    return s, series


def on(series, key, q):
    xs, ys = series["absorption_ratio"], series[key]
    order = np.argsort(xs, kind="stable")
    return np.interp(q, xs[order], ys[order])


def main(out):
    out = pathlib.Path(out)
    dirs = {"base": out / "base" / "run4", "reference": out / "reference"}
    for names in CONTROLS.values():
        for n in names:
            dirs.setdefault(n, out / n)
    runs = {n: load(d) for n, d in dirs.items() if (d / "summary.json").exists()}
    s_ref, r_ref = runs["reference"]
    q_ref = s_ref["final_absorption_ratio"]
    rows = {}
    for n, (s, r) in runs.items():
        top = 0.95 * min(r["absorption_ratio"].max(), r_ref["absorption_ratio"].max())
        q = np.linspace(0.02, top, 400)
        sw = np.sqrt(np.mean((on(r, "saturation", q) - on(r_ref, "saturation", q)) ** 2))
        h = np.sqrt(np.mean(((on(r, "bed_height", q) - on(r_ref, "bed_height", q)) / on(r_ref, "bed_height", q)) ** 2))
        rows[n] = dict(wall=s["wall_time_s"], q=abs(s["final_absorption_ratio"] - q_ref) / q_ref, sw=sw, h=h, wb=s["water_balance_error"],
                       steps=s.get("flow_steps", 0), intervals=s.get("coupled_intervals", 0), end=s.get("end"))
    print("| run | wall [s] | flow steps | intervals | final absorption error | Sw(q) RMS error | bed height(q) rel. RMS | water balance |")
    print("|---|---|---|---|---|---|---|---|")
    for n in ["reference", "base"] + [m for ms in CONTROLS.values() for m in ms if m != "base"]:
        if n in rows:
            x = rows[n]
            print(f"| {n} | {x['wall']:.1f} | {x['steps']} | {x['intervals']} | {x['q']:.2e} | {x['sw']:.2e} | {x['h']:.2e} | {x['wb']:.1e} |")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, key, label in [(axes[0], "sw", "Sw(absorption) RMS error vs the reference"), (axes[1], "q", "final absorption ratio, relative error")]:
        for cname, names in CONTROLS.items():
            pts = [(rows[n]["wall"], max(rows[n][key], 1e-12)) for n in names if n in rows]
            if pts:
                xs, ys = zip(*pts)
                ax.loglog(xs, ys, "o-" if len(pts) > 1 else "s", label=cname)
        ax.axvline(rows["reference"]["wall"], color="grey", ls=":", label="the reference's wall time")
        ax.set_xlabel("wall time [s]")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Table 1 run #4 (k0 = 10 1/s), work against precision, one control at a time")
    fig.tight_layout()
    fig.savefig(out / "work-precision.png", dpi=110)
    print(f"figure: {out / 'work-precision.png'}")


if __name__ == "__main__":
    main(sys.argv[1])
