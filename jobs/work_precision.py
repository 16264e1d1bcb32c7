#!/usr/bin/env python3
"""Work-precision study of the coupled and the dynamic flow solver (issue 13).

    python3 jobs/work_precision.py make SCENE BASE_CASE OUT_DIR     (prints the variant names)
    /usr/bin/python3 jobs/work_precision.py report SCENE OUT_DIR

SCENE is "coupled" (a Table 1 swelling scene: its case has [dem], [swelling] and a coupled
series) or "drainage" (the dynamic drainage of a rigid packing). `make` writes OUT_DIR/<name>.toml
for every variant: the base case with one control changed, and "reference" with every control at
the tightest value of the study. `report` reads OUT_DIR/base and OUT_DIR/<name>, prints a Markdown
table of wall time and errors against the reference, the orders of convergence of the controls
with a formal order (from successive differences of a control halved at each point, so they do
not depend on the reference), and draws the errors against wall time, log-log, a curve per
control, into OUT_DIR/work-precision.png. `report` needs h5py, numpy and matplotlib (Debian
python3-h5py, python3-matplotlib).
"""
import json
import math
import pathlib
import re
import sys

# control label -> (section, key, values, base value, formal order or None); the values run from
# the loosest to the tightest, and where an order is measured each halves the last.
COUPLED = {
    "DEM time-step safety": ("dem", "time_step_safety", ["0.4", "0.2", "0.1", "0.05", "0.025"], "0.2", 1),
    "saturation-change bound": ("flow.dynamic", "max_saturation_change", ["0.2", "0.1", "0.05", "0.025", "0.0125"], "0.05", 1),
    "AMG (Newton) tolerance": ("flow", "solver", ["{ tolerance = 1e-3 }", "{ tolerance = 1e-4 }", "{ tolerance = 1e-6 }", "{ tolerance = 1e-8 }", "{ tolerance = 1e-10 }"], "{ tolerance = 1e-6 }", None),
    "retriangulation trigger": ("pores", "regularity_tolerance", ["0.1", "1e-2", "1e-3", "1e-4", "0.0"], "1e-3", None),
    "DEM/flow sub-cycling cap": ("swelling", "max_dem_substeps", ["200", "32", "8", "2", "1"], "200", None),
}
DRAINAGE = {
    "saturation-change bound": ("flow.dynamic", "max_saturation_change", ["0.2", "0.1", "0.05", "0.025", "0.0125", "0.00625"], "0.05", 1),
    "AMG (Newton) tolerance": ("flow", "solver", ["{ tolerance = 1e-3 }", "{ tolerance = 1e-4 }", "{ tolerance = 1e-6 }", "{ tolerance = 1e-8 }", "{ tolerance = 1e-10 }"], "{ tolerance = 1e-6 }", None),
    "Newton (Picard) tolerance": ("flow.dynamic", "picard_tolerance", ["0.1", "1e-2", "1e-3", "1e-4", "1e-6"], "1e-3", None),
}
# The reference code's step rule: one point of its own.
STEP_RULE = ("flow.dynamic", "time_step", '"reference"')


def controls(scene):
    return {"coupled": COUPLED, "drainage": DRAINAGE}[scene]


def short(section, key, value):
    if key == "solver":
        key, value = "tolerance", value.split("=")[1].strip(" }")
    return f"{key}-{value}"


def set_key(text, section, key, value):
    """The case text with `key = value` in `[section]` (replaced, or added after the header)."""
    lines = text.split("\n")
    start = next((i for i, l in enumerate(lines) if l.strip() == f"[{section}]"), None)
    if start is None:
        return text.rstrip("\n") + f"\n\n[{section}]\n{key} = {value}\n"
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("[")), len(lines))
    for i in range(start + 1, end):
        if re.match(rf"{re.escape(key)}\s*=", lines[i]):
            lines[i] = re.sub(r"^(\S+\s*=\s*)(\{[^}]*\}|\"[^\"]*\"|\S+)", lambda m: m.group(1) + value, lines[i])
            return "\n".join(lines)
    lines.insert(start + 1, f"{key} = {value}")
    return "\n".join(lines)


def variants(scene):
    """(name, [(section, key, value)]) of every run but the base."""
    out = []
    cs = controls(scene)
    for label, (sec, key, values, base, _) in cs.items():
        for v in values:
            if v != base:
                out.append((short(sec, key, v), [(sec, key, v)]))
    out.append(("step-rule-reference", [STEP_RULE]))
    out.append(("reference", [(sec, key, values[-1]) for (sec, key, values, _, _) in cs.values()]))
    return out


def make(scene, base_case, out):
    out = pathlib.Path(out)
    text = pathlib.Path(base_case).read_text()
    for name, edits in variants(scene):
        t = text
        for sec, key, v in edits:
            t = set_key(t, sec, key, v)
        t = re.sub(r'(?m)^dir = .*$', f'dir = "{out / name}"', t)
        (out / f"{name}.toml").write_text(t)
        print(name)


def load(d, scene):
    s = json.loads((d / "summary.json").read_text())
    h5 = next(p for p in d.glob("*.h5") if p.name != "checkpoint.h5")
    import h5py

    with h5py.File(h5, "r") as f:
        if scene == "coupled":
            g = f["coupled_series"]
            series = {k: g[k][()] for k in ("absorption_ratio", "saturation", "bed_height")}
        else:
            g = f["flow_series"]
            series = {k: g[k][()] for k in ("time", "saturation")}
    return s, series


def interp(xs, ys, q):
    import numpy as np

    order = np.argsort(xs, kind="stable")
    return np.interp(q, xs[order], ys[order])


def errors(scene, s, r, s_ref, r_ref):
    """The errors of a run against the reference: (final figure, curve L2, second curve, balance)."""
    import numpy as np

    if scene == "coupled":
        q_ref = s_ref["final_absorption_ratio"]
        top = 0.95 * min(r["absorption_ratio"].max(), r_ref["absorption_ratio"].max())
        q = np.linspace(0.02, top, 400)
        sw = np.sqrt(np.mean((interp(r["absorption_ratio"], r["saturation"], q) - interp(r_ref["absorption_ratio"], r_ref["saturation"], q)) ** 2))
        h_ref = interp(r_ref["absorption_ratio"], r_ref["bed_height"], q)
        h = np.sqrt(np.mean(((interp(r["absorption_ratio"], r["bed_height"], q) - h_ref) / h_ref) ** 2))
        final = abs(s["final_absorption_ratio"] - q_ref) / q_ref
    else:
        top = min(r["time"].max(), r_ref["time"].max())
        t = np.linspace(0.0, top, 2000)
        sw = np.sqrt(np.mean((np.interp(t, r["time"], r["saturation"]) - np.interp(t, r_ref["time"], r_ref["saturation"])) ** 2))
        # The time to drain half the water that drains, relative to the reference's.
        def half(x):
            s0, s1 = x["saturation"][0], x["saturation"][-1]
            k = np.argmax(x["saturation"] <= 0.5 * (s0 + s1))
            return x["time"][k]

        h = abs(half(r) - half(r_ref)) / half(r_ref)
        final = abs(s["final_saturation"] - s_ref["final_saturation"])
        # The steady state does not depend on the time step: the order is read on a transient
        # figure, the time to drain half of what drains.
        return dict(final=final, curve=sw, second=h, wb=s.get("water_balance_error", float("nan")), figure=half(r))
    return dict(final=final, curve=sw, second=h, wb=s.get("water_balance_error", float("nan")), figure=s["final_absorption_ratio"])


def report(scene, out):
    import numpy as np

    out = pathlib.Path(out)
    cs = controls(scene)
    base_dir = out / "base"
    names = {"base": base_dir, "reference": out / "reference", "step-rule-reference": out / "step-rule-reference"}
    for sec, key, values, base, _ in cs.values():
        for v in values:
            if v != base:
                names[short(sec, key, v)] = out / short(sec, key, v)
    runs = {n: load(d, scene) for n, d in names.items() if (d / "summary.json").exists()}
    missing = [n for n in names if n not in runs]
    s_ref, r_ref = runs["reference"]
    rows = {n: dict(errors(scene, s, r, s_ref, r_ref), wall=s["wall_time_s"], steps=s.get("flow_steps", 0), intervals=s.get("coupled_intervals", 0), end=s.get("end"))
            for n, (s, r) in runs.items()}
    if scene == "coupled":
        heads = ["final absorption, rel. error", "Sw(absorption) L2", "bed height(absorption), rel. L2"]
    else:
        heads = ["final Sw, abs. error", "Sw(t) L2", "half-drainage time, rel. error"]
    print("| run | wall [s] | flow steps | intervals | " + " | ".join(heads) + " | water balance | end |")
    print("|---|---|---|---|---|---|---|---|---|")

    def label(n):
        for clabel, (sec, key, values, base, _) in cs.items():
            for v in values:
                if n == short(sec, key, v):
                    return f"{key} = {v}"
        return {"base": "base (the case's defaults)", "reference": "reference (every control at its tightest)", "step-rule-reference": 'time_step = "reference"'}.get(n, n)

    order_names = ["reference", "base", "step-rule-reference"] + [short(sec, key, v) for (sec, key, values, base, _) in cs.values() for v in values if v != base]
    for n in order_names:
        if n in rows:
            x = rows[n]
            print(f"| {label(n)} | {x['wall']:.1f} | {x['steps']} | {x['intervals']} | {x['final']:.2e} | {x['curve']:.2e} | {x['second']:.2e} | {x['wb']:.1e} | {x['end']} |")
    if missing:
        print(f"\nmissing runs: {', '.join(missing)}")
    # Orders from successive differences: with the control halved at each point, |Q(h) - Q(h/2)|
    # falls by 2^p for a method of order p.
    what = "the final absorption ratio" if scene == "coupled" else "the half-drainage time"
    print(f"\nOrders from successive differences of {what} (control halved at each point):")
    for clabel, (sec, key, values, base, formal) in cs.items():
        if formal is None:
            continue
        seq = ["base" if v == base else short(sec, key, v) for v in values]
        q = [rows[n]["figure"] if n in rows else None for n in seq]
        d = [abs(a - b) if a is not None and b is not None else None for a, b in zip(q, q[1:])]
        ps = [f"{math.log2(a / b):.2f}" if a and b else "-" for a, b in zip(d, d[1:])]
        print(f"- {clabel} ({', '.join(values)}): differences {', '.join(f'{x:.2e}' if x is not None else '-' for x in d)}; orders {', '.join(ps)} (formal {formal})")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4))
    for ax, key, title in zip(axes, ["curve", "final", "second"], [heads[1], heads[0], heads[2]]):
        for clabel, (sec, k, values, base, _) in cs.items():
            seq = ["base" if v == base else short(sec, k, v) for v in values]
            pts = [(rows[n]["wall"], max(rows[n][key], 1e-12)) for n in seq if n in rows and n != "reference"]
            if pts:
                xs, ys = zip(*pts)
                ax.loglog(xs, ys, "o-", label=clabel)
        if "step-rule-reference" in rows:
            ax.loglog([rows["step-rule-reference"]["wall"]], [max(rows["step-rule-reference"][key], 1e-12)], "k*", ms=10, label='time_step = "reference"')
        ax.loglog([rows["base"]["wall"]], [max(rows["base"][key], 1e-12)], "ro", mfc="none", ms=12, label="the defaults")
        ax.axvline(rows["reference"]["wall"], color="grey", ls=":", label="the reference's wall time")
        ax.set_xlabel("wall time [s]")
        ax.set_ylabel(title)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    what = "Table 1 swelling scene" if scene == "coupled" else "dynamic drainage"
    fig.suptitle(f"{what}: error against wall time, one control at a time ({out.name})")
    fig.tight_layout()
    fig.savefig(out / "work-precision.png", dpi=100)
    print(f"\nfigure: {out / 'work-precision.png'}")


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "make":
        make(sys.argv[2], sys.argv[3], sys.argv[4])
    elif len(sys.argv) == 4 and sys.argv[1] == "report":
        report(sys.argv[2], sys.argv[3])
    else:
        sys.exit(__doc__)
