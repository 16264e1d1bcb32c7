# Peer benchmark: the cost of building Yade's pore network (PFV FlowEngine) on a fixed packing.
#
#   OMP_NUM_THREADS=1 yade -j1 -n -x jobs/peers/yade_pores.py PACKING [REPEAT] [--maxmin]
#
# PACKING: text file, one grain per line "x y z r" (SI), '#' comments, one "# box xmin ymin zmin
# xmax ymax zmax" header giving the six walls. REPEAT (default 5): how many times the pore network
# is built from scratch; the times reported are medians over the repeats. --maxmin places
# FlowEngine's six bounding planes at the grains' extreme coordinates instead of at the walls.
# The last line printed is "RESULT {json}" (see README.md for the keys and what each time covers).
import json
import math
import os
import sys
import time

import yade
from yade import utils
from yade.wrapper import FlowEngine, ForceResetter, Omega, PyRunner, TesselationWrapper


def die(msg):
    sys.stderr.write("yade_pores: " + msg + "\n")
    sys.exit(2)


# The packing reader is shared with the other peer scripts (packing_io.py beside this one).
sys.path.insert(0, os.path.dirname(os.path.abspath(sys.argv[0])))
from packing_io import read_packing  # noqa: E402


def median(v):
    s = sorted(v)
    m = len(s) // 2
    return s[m] if len(s) % 2 else 0.5 * (s[m - 1] + s[m])


args = [a for a in sys.argv[1:] if a != '--maxmin']
use_max_min = len(args) != len(sys.argv) - 1
if not 1 <= len(args) <= 2:
    die("usage: yade -j1 -n -x yade_pores.py PACKING [REPEAT] [--maxmin]")
packing = args[0]
try:
    repeats = int(args[1]) if len(args) > 1 else 5
except ValueError:
    die("REPEAT must be an integer")
if repeats < 1:
    die("REPEAT must be >= 1")
try:
    grains, box = read_packing(packing)
except (OSError, ValueError) as e:
    die(str(e))
n = len(grains)

O = Omega()
if O.numThreads != 1:
    die("Yade runs %d threads; start it with 'yade -j1' (one core)" % O.numThreads)

# FlowEngine's default wallIds are 0..5 in the order xmin, xmax, ymin, ymax, zmin, zmax, so the
# walls go in first, in that order; the grains (fixed, no DEM) get ids 6..n+5.
for axis in range(3):
    O.bodies.append(utils.wall(box[axis], axis=axis, sense=1))
    O.bodies.append(utils.wall(box[axis + 3], axis=axis, sense=-1))
O.bodies.append([utils.sphere((x, y, z), r, fixed=True) for (x, y, z, r) in grains])
WALLS = set(range(6))

O.dt = 1e-6  # FlowEngine's volume update divides by dt; nothing moves, so its value is irrelevant.
O.timingEnabled = True  # fills FlowEngine.timingDeltas

marks = {}


def mark(key):
    marks[key] = time.perf_counter()


def new_flow(**extra):
    # Same boundary conditions as yade_permeability.py (dP = 1 Pa along z), so that the timed linear
    # solve is the permeameter's.
    return FlowEngine(boundaryUseMaxMin=[use_max_min] * 6, viscosity=1e-3, permeabilityFactor=1.0,
                      bndCondIsPressure=[False, False, False, False, True, True],
                      bndCondValue=[0, 0, 0, 0, 1.0, 0], meshUpdateInterval=-1, defTolerance=-1,
                      # Runs inside buildTriangulation right after the regular triangulation, its
                      # Voronoi centres and the fictitious-cell flags, before any throat geometry.
                      blockHook='mark("triangulated")', **extra)


samples = []
for rep in range(repeats):
    flow = new_flow()  # a fresh engine (first=True): the full initial build
    O.engines = [ForceResetter(), PyRunner(command='mark("start")', iterPeriod=1, initRun=True), flow]
    marks.clear()
    t0 = time.perf_counter()
    O.run(1, True)
    wall = time.perf_counter() - t0
    if 'start' not in marks or 'triangulated' not in marks:
        die("internal: the timing hooks did not run")
    d = {}
    for label, nsec, count in flow.timingDeltas.data:
        d[label] = d.get(label, 0.0) + 1e-9 * nsec
    for label in ('Position buffer', 'Triangulating', 'Update_Volumes', 'Factorize + Solve'):
        if label not in d:
            die("FlowEngine.timingDeltas has no '%s' entry (got %s)" % (label, sorted(d)))
    geom = d['Position buffer'] + d['Triangulating'] + d['Update_Volumes']
    tri = marks['triangulated'] - marks['start']
    # Yade's own regular triangulation of the same spheres, through TesselationWrapper (spatially
    # sorted bulk insertion, no bounding spheres, no Voronoi centres).
    tw = TesselationWrapper()
    t0 = time.perf_counter()
    tw.triangulate()
    tw_tri = time.perf_counter() - t0
    samples.append(dict(triangulation_s=tri, pore_geometry_s=geom, throat_geometry_s=geom - tri,
                        solve_s=d['Factorize + Solve'],
                        forces_s=sum(v for k, v in d.items() if k not in (
                            'Position buffer', 'Triangulating', 'Update_Volumes', 'Factorize + Solve')),
                        engine_s=sum(d.values()), run_s=wall, tw_triangulation_s=tw_tri))
    print("INFO rep=%d %s" % (rep, " ".join("%s=%.6f" % kv for kv in sorted(samples[-1].items()))))
    sys.stdout.flush()

# Cell census on the last build (untimed): finite cells, and those with 1..3 fictitious vertices
# (vertices that are the bounding planes' huge spheres, which carry the wall ids 0..5).
cells = flow.nCells()
by_fict = [0, 0, 0, 0]
cell_volume = 0.0
for i in range(cells):
    k = sum(1 for v in flow.getVertices(i) if v in WALLS)
    by_fict[min(k, 3)] += 1
    cell_volume += abs(flow.getCellVolume(flow.getCellBarycenter(i)))
q_top = flow.getBoundaryFlux(5)

# Void volume as Yade sees it: an extra, untimed build with iniVoidVolumes, which stores
# 1/(cell volume - solid volume in the cell) per cell.
vflow = new_flow(iniVoidVolumes=True, pressureForce=False)
O.engines = [ForceResetter(), PyRunner(command='mark("start")', iterPeriod=1, initRun=True), vflow]
O.run(1, True)
void_volume = 0.0
for i in range(vflow.nCells()):
    inv = vflow.getCellInvVoidVolume(i)
    if inv > 0:
        void_volume += 1.0 / inv

box_volume = (box[3] - box[0]) * (box[4] - box[1]) * (box[5] - box[2])
solid = sum(4.0 / 3.0 * math.pi * r ** 3 for (_, _, _, r) in grains)
med = {k: median([s[k] for s in samples]) for k in samples[0]}
print("INFO cells=%d real_cells=%d fictitious_cells=%d (1/2/3 fictitious vertices: %d/%d/%d) "
      "cell_volume=%.9e box_volume=%.9e void_volume=%.9e yade_porosity=%.5f spheres_porosity=%.5f "
      "flux_top_dP1Pa=%.6e bounds=%s"
      % (cells, by_fict[0], cells - by_fict[0], by_fict[1], by_fict[2], by_fict[3], cell_volume,
         box_volume, void_volume, void_volume / cell_volume, 1.0 - solid / box_volume, q_top,
         'maxmin' if use_max_min else 'walls'))
result = dict(grains=n, cells=cells, real_cells=by_fict[0], fictitious_cells=cells - by_fict[0],
              triangulation_s=med['triangulation_s'], pore_geometry_s=med['pore_geometry_s'],
              throat_geometry_s=med['throat_geometry_s'], solve_s=med['solve_s'],
              forces_s=med['forces_s'], engine_s=med['engine_s'],
              tw_triangulation_s=med['tw_triangulation_s'],
              min_pore_geometry_s=min(s['pore_geometry_s'] for s in samples),
              cell_volume_m3=cell_volume, void_volume_m3=void_volume, box_volume_m3=box_volume,
              repeats=repeats, bounds='maxmin' if use_max_min else 'walls',
              use_solver=flow.useSolver, threads=O.numThreads, yade_version=yade.config.version)
print("RESULT " + json.dumps(result, sort_keys=True))
sys.stdout.flush()
