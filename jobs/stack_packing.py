#!/usr/bin/env python3
"""Stacks COPIES copies of a swell-hpc packing file along z (each shifted by the box height), for the
weak-scaling study of the coupled step (jobs/slurm/coupled-weak.sbatch): a bed whose height, and
grain count, grow with the rank count while every slab keeps the same grains. The seams between
copies are wall-flat layers; they cost what the bed costs and are not physics.
    python3 jobs/stack_packing.py IN.txt COPIES OUT.txt"""
import sys

src, copies, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
box, grains = None, []
for line in open(src):
    if line.startswith("# box"):
        box = [float(x) for x in line.split()[2:8]]
    elif line.strip() and not line.startswith("#"):
        grains.append([float(x) for x in line.split()])
if box is None:
    sys.exit(f"{src}: no '# box x0 y0 z0 x1 y1 z1' line")
h = box[5] - box[2]
with open(out, "w") as f:
    f.write(f"# swell-hpc packing: x y z r [m], one grain per line, in grain-id order ({copies} copies of {src})\n")
    f.write(f"# box {box[0]} {box[1]} {box[2]} {box[3]} {box[4]} {box[2] + copies * h}\n")
    for k in range(copies):
        for x, y, z, r in grains:
            f.write(f"{x!r} {y!r} {z + k * h!r} {r!r}\n")
