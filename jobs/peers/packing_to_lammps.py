#!/usr/bin/env python3
"""Convert a swell-hpc packing file to a LAMMPS data file plus a small include file.

    packing_to_lammps.py PACKING OUT_PREFIX [--density RHO]

PACKING: one grain per line "x y z r" in SI units, '#' comments, and one header line
"# box xmin ymin zmin xmax ymax zmax" giving the six planar walls.

Writes
  OUT_PREFIX.data      atom_style sphere data file (id type diameter density x y z); the
                       simulation box is the wall box enlarged by one largest diameter on every
                       side, so that a grain pressed into a wall never leaves the LAMMPS box;
  OUT_PREFIX.geom.in   LAMMPS 'variable' lines: wxlo wxhi wylo wyhi wzlo wzhi (the walls),
                       dmax (largest diameter) and skin (0.1 * dmax), read by lammps_bench.in.
Standard library only.
"""
import argparse
import os
import sys


# The packing reader is shared with the other peer scripts (packing_io.py beside this one).
sys.path.insert(0, os.path.dirname(os.path.abspath(sys.argv[0])))
from packing_io import read_packing  # noqa: E402


def convert(packing, prefix, density=1000.0):
    grains, box = read_packing(packing)
    dmax = 2.0 * max(g[3] for g in grains)
    lo = [box[i] - dmax for i in range(3)]
    hi = [box[i + 3] + dmax for i in range(3)]
    outside = sum(1 for (x, y, z, _) in grains
                  if not all(box[i] <= c <= box[i + 3] for i, c in enumerate((x, y, z))))
    if outside:
        raise ValueError("%s: %d grain centres lie outside the wall box" % (packing, outside))
    with open(prefix + ".data", "w") as f:
        f.write("LAMMPS data file from %s (packing_to_lammps.py)\n\n" % packing)
        f.write("%d atoms\n1 atom types\n\n" % len(grains))
        for i, name in enumerate("xyz"):
            f.write("%.12e %.12e %slo %shi\n" % (lo[i], hi[i], name, name))
        f.write("\nAtoms # sphere\n\n")
        for k, (x, y, z, r) in enumerate(grains, 1):
            f.write("%d 1 %.12e %.12e %.12e %.12e %.12e\n" % (k, 2.0 * r, density, x, y, z))
    with open(prefix + ".geom.in", "w") as f:
        f.write("# walls and neighbour skin for %s (packing_to_lammps.py)\n" % packing)
        for i, name in enumerate("xyz"):
            f.write("variable w%slo equal %.12e\n" % (name, box[i]))
            f.write("variable w%shi equal %.12e\n" % (name, box[i + 3]))
        f.write("variable dmax equal %.12e\n" % dmax)
        f.write("variable skin equal %.12e\n" % (0.1 * dmax))
    return len(grains), box


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("packing")
    ap.add_argument("out_prefix")
    ap.add_argument("--density", type=float, default=1000.0, help="kg/m^3 (default 1000)")
    a = ap.parse_args()
    try:
        n, box = convert(a.packing, a.out_prefix, a.density)
    except (OSError, ValueError) as e:
        sys.exit("packing_to_lammps: %s" % e)
    print("packing_to_lammps: %d grains, walls %s -> %s.data, %s.geom.in"
          % (n, " ".join("%g" % v for v in box), a.out_prefix, a.out_prefix))


if __name__ == "__main__":
    main()
