"""Scenes with and without the fluid forces, side by side against the absorption ratio (issue 14).

    /usr/bin/python3 jobs/forces_compare.py OUT_DIR SCENE... > table.md

For each SCENE (a number N: the runs OUT_DIR/runN and OUT_DIR/runN-forces), reads the
/coupled_series of both run files and prints, at the absorption ratios both runs reached, the bed
height, the porosity of the pore network, the water saturation and the capillary pressure
(interface units), each with and without the forces and the change in per cent. A run that was
stopped (killed, or ended by an error) is read as far as its file goes: the series are flushed row by
row. Rows are taken at the first series row at or beyond each ratio (no interpolation).
"""

import json
import os
import sys

import h5py
import numpy as np

RATIOS = [0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
FIGURES = [  # (dataset, label, scale to the printed unit, format)
    ("bed_height", "bed height [mm]", 1e3, "{:.3f}"),
    ("porosity", "porosity", 1.0, "{:.3f}"),
    ("saturation", "Sw", 1.0, "{:.3f}"),
    ("capillary_pressure_interface_avg", "pc [Pa]", 1.0, "{:.0f}"),
]


def series(run):
    """The run's coupled series (absorption ratio first), its case name and how it ended."""
    summary_path = os.path.join(run, "summary.json")
    name = os.path.basename(run.rstrip("/"))
    end = "stopped (no summary.json)"
    if os.path.exists(summary_path):
        s = json.load(open(summary_path))
        name = s.get("case", name)
        end = s.get("end_cause", s.get("end", "?"))
    with h5py.File(os.path.join(run, f"{name}.h5"), "r") as f:
        g = f["coupled_series"]
        data = {k: g[k][:] for k in ["absorption_ratio", "time"] + [d for d, _, _, _ in FIGURES]}
    return data, end


def row_at(data, ratio):
    q = data["absorption_ratio"]
    i = int(np.searchsorted(q, ratio))
    return None if i >= len(q) else i


def main():
    out, scenes = sys.argv[1], sys.argv[2:]
    for scene in scenes:
        plain, pend = series(os.path.join(out, f"run{scene}"))
        forced, fend = series(os.path.join(out, f"run{scene}-forces"))
        print(f"#{scene}: without the forces {pend} at {1e3 * plain['time'][-1]:.2f} ms, "
              f"absorption {plain['absorption_ratio'][-1]:.3f} g/g; with them {fend} at "
              f"{1e3 * forced['time'][-1]:.2f} ms, {forced['absorption_ratio'][-1]:.3f} g/g\n")
        head = " | ".join(f"{label}: without, with, change" for _, label, _, _ in FIGURES)
        print(f"| absorption [g/g] | time without, with [ms] | {head} |")
        print("|---" * (2 + len(FIGURES)) + "|")
        for ratio in RATIOS:
            i, j = row_at(plain, ratio), row_at(forced, ratio)
            if i is None or j is None:
                continue
            cells = [f"{ratio:.2f}", f"{1e3 * plain['time'][i]:.2f}, {1e3 * forced['time'][j]:.2f}"]
            for d, _, scale, fmt in FIGURES:
                a, b = scale * plain[d][i], scale * forced[d][j]
                change = f"{100 * (b - a) / a:+.1f} %" if a != 0 else "-"
                cells.append(f"{fmt.format(a)}, {fmt.format(b)}, {change}")
            print("| " + " | ".join(cells) + " |")
        print()


if __name__ == "__main__":
    main()
