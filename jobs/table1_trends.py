#!/usr/bin/env python3
"""The paper's trends (Sweijen et al. 2020, Figs. 6-10) read off the Table 1 runs.

    python3 jobs/table1_trends.py RUN_DIR [RUN_DIR ...]

Each RUN_DIR holds a run's `summary.json` and its HDF5 file with the `/coupled_series` group. For
each run the script prints the series at fixed absorption ratios (interpolated linearly between
rows) and the figures the paper's statements are about; the statements themselves and our reading
are in docs/results.md. Needs h5py (Debian python3-h5py).
"""
import json
import pathlib
import sys

import h5py
import numpy as np


def load(run_dir):
    d = pathlib.Path(run_dir)
    s = json.loads((d / "summary.json").read_text())
    h5 = next(p for p in d.glob("*.h5") if p.name != "checkpoint.h5")
    with h5py.File(h5, "r") as f:
        g = f["coupled_series"]
        series = {k: g[k][()] for k in g.keys()}
    return s, series


def at(series, key, q, x="absorption_ratio"):
    """series[key] at x = q, linear between rows (x rises with absorption); NaN outside."""
    xs, ys = series[x], series[key]
    if len(xs) == 0 or q < xs.min() or q > xs.max():
        return float("nan")
    order = np.argsort(xs, kind="stable")
    return float(np.interp(q, xs[order], ys[order]))


def main(dirs):
    ratios = [0.1, 0.2, 0.3, 0.4, 0.5]
    print("absorption ratios [g/g]:", ", ".join(f"{q:.1f}" for q in ratios))
    for run_dir in dirs:
        s, se = load(run_dir)
        name = s.get("case", run_dir)
        a = se["absorption_ratio"]
        print(f"\n{name}: {len(a)} rows, end: {s.get('end_cause', s.get('end'))}, final absorption {s['final_absorption_ratio']:.4f} g/g, "
              f"Sw {s['final_saturation']:.4f}, bed {1e3 * s['bed_height_initial_m']:.3f} -> {1e3 * s['bed_height_final_m']:.3f} mm")
        for key, unit, scale in [("saturation", "-", 1.0), ("capillary_pressure_interface_avg", "Pa", 1.0),
                                 ("capillary_pressure_volume_avg", "Pa", 1.0), ("interfacial_area", "mm^2", 1e6),
                                 ("normalised_swelling_rate", "-", 1.0), ("bed_height", "mm", 1e3), ("wetted_fraction", "-", 1.0),
                                 ("porosity", "-", 1.0)]:
            vals = "  ".join(f"{scale * at(se, key, q):10.4g}" for q in ratios)
            print(f"  {key:<34} [{unit:>4}] {vals}")
        pc = se["capillary_pressure_interface_avg"]
        pc = pc[np.isfinite(pc)]
        print(f"  largest interface-averaged pc {pc.max() if len(pc) else float('nan'):.1f} Pa;"
              f" largest bed height {1e3 * se['bed_height'].max():.3f} mm at absorption {a[np.argmax(se['bed_height'])]:.3f} g/g")
        rate = se["normalised_swelling_rate"]
        ok = np.isfinite(rate) & (a > 0)
        if ok.sum() > 2:
            slope = np.polyfit(a[ok], rate[ok], 1)[0]
            print(f"  swelling rate against absorption: slope {slope:.3g} per g/g (Fig. 7: falls)")
        print(f"  water balance {s.get('water_balance_error', float('nan')):.2e}, truncated removed {s.get('truncated_removed_m3', 0) / s['initial_water_m3']:.4f}"
              f" and added {s.get('truncated_added_m3', 0) / s['initial_water_m3']:.4f} of the initial water, rebuilds {s.get('retriangulations', 0)}")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
