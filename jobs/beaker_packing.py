#!/usr/bin/env python3
"""The generated dry bed of the 2-million-grain beaker (issue 16, cases/beaker-2M.toml): equal beads
of 460 um on a jittered simple cubic lattice filling the beaker's 5 cm square section, 172 layers
(8.0 cm) deep, 2 006 208 beads, solid fraction 0.51 (porosity 0.49).

Why a lattice: the issue allows a generated packing ("compaction is not required"), and a bed that
fills its box side to side keeps every wall covered by grains, so the pore cells stay a few
diameters across, as in a packed bed. Random placement reaches only a solid fraction of about 0.2
at this count in the full 0.2 m beaker, and the walls of such a loose cloud are met by so few
grains that their flat cells reach 68 diameters (docs/performance.md). The lattice spacing is the
diameter / 0.99 and each coordinate is jittered by +-1 % of the spacing (seeded), so that no four
points are cospherical by construction and about a third of the neighbour pairs overlap by up to
1 % of the spacing: the DEM steps have contacts to resolve.
    python3 jobs/beaker_packing.py OUT.txt [SEED]"""
import random
import sys

out = sys.argv[1]
seed = int(sys.argv[2]) if len(sys.argv) > 2 else 2000000
d = 460e-6  # bead diameter [m]
s = d / 0.99  # lattice spacing [m]
n_xy, n_z = 108, 172  # 108 spacings = 5.02 cm; 172 layers = 7.99 cm
jitter = 0.01 * s
rng = random.Random(seed)
with open(out, "w") as f:
    f.write(f"# swell-hpc packing: x y z r [m], one grain per line, in grain-id order "
            f"(jobs/beaker_packing.py, seed {seed}, {n_xy}x{n_xy}x{n_z} jittered cubic lattice)\n")
    f.write(f"# box 0.0 0.0 0.0 {n_xy * s!r} {n_xy * s!r} {n_z * s!r}\n")
    for k in range(n_z):
        for j in range(n_xy):
            for i in range(n_xy):
                x, y, z = ((a + 0.5) * s + rng.uniform(-jitter, jitter) for a in (i, j, k))
                f.write(f"{x!r} {y!r} {z!r} {0.5 * d!r}\n")
