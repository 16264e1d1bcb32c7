#!/usr/bin/env python3
"""The scaling model of the coupled step (issue 16; docs/performance.md, "Scale"): per-rank cost of
one coupled interval from measured per-grain and per-unit costs, halo volumes, AMG iteration growth
and reduction latency, and the weak-scaling efficiency it predicts at 64, 256 and 1024 ranks for a
per-rank load equal to that of the 0.2 m column and of the 2-million-grain beaker on two ranks
here, with the slab-thickness limits of the 1-D decomposition. Every parameter is printed with the
measurement it comes from; edit PARAMS (or pass KEY=VALUE arguments) for another machine.
    python3 jobs/scaling_model.py [KEY=VALUE ...]"""
import math, sys

PARAMS = {
    # DEM: grain-steps per second per core in the packed column (cases/column/packing.toml, 2 ranks:
    # 3.69e6 grain-steps/s over both) and the doubles sent per ghost per step.
    "dem_grain_step_s": 1 / 1.85e6,
    "dem_doubles_per_ghost": 12,
    "dem_reductions_per_step": 6,
    # Substeps of the DEM per coupled interval (1 .. 200; the column's first intervals take 1).
    "substeps": 1,
    # Flow, per coupled interval of the column's swelling window (cases/column-0.2m.toml, 2 ranks,
    # 5 intervals): 276 linear solves (842 flow steps tried, 465 Picard passes), 21.8 PCG-AMG
    # iterations per solve at 264 526 units, 47 ms per iteration for 132k units per rank, 120 AMG
    # setups of 0.44 s. Iteration growth per doubling of the units: 10 % (permeameter: 11, 10, 14
    # iterations at 8.8e3, 8.4e4, 2.6e5 units).
    "solves_per_interval": 276,
    "amg_iterations": 21.8,
    "amg_units_ref": 2.65e5,
    "amg_growth_per_doubling": 0.10,
    "amg_unit_iteration_s": 47e-3 / 1.32e5,
    "setups_per_interval": 120,
    "amg_unit_setup_s": 0.44 / 1.32e5,
    "amg_levels": 6,
    "units_per_grain": 2.78,
    # Geometry: a re-triangulation every interval, 5.2 s for 47 500 grains per rank (the column).
    "geometry_grain_s": 5.2 / 47500,
    # Network: latency and bandwidth of one message (EDR InfiniBand class), allreduce as log2 P
    # latencies.
    "alpha_s": 2e-6,
    "beta_bytes_s": 10e9,
    # Geometry of the beds: grain diameter, triangulation halo in diameters, DEM interaction range.
    "d": 460e-6,
    "halo_diameters": 4.0,
    "r_dem": 460e-6 * 1.1,
    # Swelling from the pore water alone (Table 1: about 0.62 g/g absorbed): R / R0 = 1.62^(1/3).
    "swollen_diameter_ratio": 1.17,
}

BEDS = {
    # name: (grains per rank at 2 ranks, section [m^2], bed height [m], total grains)
    "0.2 m column (6.3 mm square)": (47500, 0.0063**2, 0.193, 95000),
    "beaker (5 x 5 cm, 0.2 m)": (1000000, 0.05**2, 0.2, 2000000),
}


def interval_cost(p, grains_per_rank, section, ranks, total_grains):
    """Seconds per coupled interval on one rank, split by stage."""
    density = total_grains / (section * BEDS_H[section])  # grains per m^3
    ghosts = 2 * density * section * p["r_dem"] if ranks > 1 else 0
    halo_cells_grains = 2 * density * section * p["halo_diameters"] * p["d"] if ranks > 1 else 0
    lg = math.log2(max(ranks, 1))
    dem = p["substeps"] * (
        (grains_per_rank + 0.5 * ghosts) * p["dem_grain_step_s"]
        + (2 * p["alpha_s"] + ghosts * p["dem_doubles_per_ghost"] * 8 / p["beta_bytes_s"] if ranks > 1 else 0)
        + p["dem_reductions_per_step"] * p["alpha_s"] * lg
    )
    geometry = (grains_per_rank + halo_cells_grains) * p["geometry_grain_s"] + 4 * p["alpha_s"] * lg
    units_total = total_grains * p["units_per_grain"]
    iters = p["amg_iterations"] * (1 + p["amg_growth_per_doubling"] * max(0.0, math.log2(units_total / p["amg_units_ref"])))
    per_iter = grains_per_rank * p["units_per_grain"] * p["amg_unit_iteration_s"] + (
        p["amg_levels"] * 2 * p["alpha_s"] + 2 * p["alpha_s"] * lg if ranks > 1 else 0)
    setups = p["setups_per_interval"] * (grains_per_rank * p["units_per_grain"] * p["amg_unit_setup_s"] + (p["amg_levels"] * 4 * p["alpha_s"] if ranks > 1 else 0))
    flow = p["solves_per_interval"] * iters * per_iter + setups
    return {"dem": dem, "geometry": geometry, "flow": flow, "iterations": iters}


def main():
    p = dict(PARAMS)
    for a in sys.argv[1:]:
        k, v = a.split("=", 1)
        if k not in p:
            sys.exit(f"unknown parameter {k}; known: {', '.join(p)}")
        p[k] = float(v)
    print("# parameters")
    for k, v in p.items():
        print(f"#   {k} = {v:g}")
    print()
    print("| bed (per-rank load as on 2 ranks here) | ranks | grains | AMG iterations | DEM s | geometry s | flow s | weak efficiency |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for name, (per_rank, section, height, total) in BEDS.items():
        BEDS_H[section] = height
        base = None
        for ranks in (2, 64, 256, 1024):
            n = per_rank * ranks
            c = interval_cost(p, per_rank, section, ranks, n)
            # The stacked bed keeps the section; its height grows with the ranks.
            BEDS_H[section] = height * ranks / 2
            c = interval_cost(p, per_rank, section, ranks, n)
            BEDS_H[section] = height
            t = c["dem"] + c["geometry"] + c["flow"]
            base = base or t
            print(f"| {name} | {ranks} | {n:.3g} | {c['iterations']:.1f} | {c['dem']:.3g} | {c['geometry']:.3g} | {c['flow']:.3g} | {base / t:.2f} |")
    print()
    print("Slab limits of the 1-D decomposition (the slab must be thicker than the triangulation halo,")
    print("halo_diameters x the largest diameter; docs/performance.md):")
    for name, (_, section, height, total) in BEDS.items():
        for label, dmax in (("dry", p["d"]), ("swollen by its pore water", p["d"] * p["swollen_diameter_ratio"])):
            halo = p["halo_diameters"] * dmax
            # A swollen bed is taller: its height grows with the grains' volume over the section at the
            # same porosity, capped here by the dry height times the radius ratio cubed.
            h = height if label == "dry" else height * p["swollen_diameter_ratio"] ** 3
            print(f"  {name}, {label}: halo {halo * 1e3:.2f} mm, bed {h:.3g} m, at most {int(h / halo)} slabs")


BEDS_H = {}
if __name__ == "__main__":
    main()
