# Peer benchmark: saturated permeameter on a fixed packing with Yade's PFV FlowEngine.
#
#   OMP_NUM_THREADS=1 yade -j1 -n -x jobs/peers/yade_permeability.py PACKING [--clamp on|off]
#       [--dp PA] [--mu PAS] [--solver N] [--maxmin]
#
# PACKING: text file, one grain per line "x y z r" (SI), '#' comments, one "# box xmin ymin zmin
# xmax ymax zmax" header giving the six walls. Pressure dP at the bottom (zmin), 0 at the top
# (zmax), no flow through the four sides; K = Q mu L / (A dP) with Q the flux through the top,
# L = zmax - zmin and A = (xmax - xmin)(ymax - ymin) of the box (of the grains' extents with
# --maxmin).
#   --clamp on|off  FlowEngine.clampKValues: clamp each throat conductance to
#                   [minKdivKmean, maxKdivKmean] x the mean (Yade's default: on)
#   --dp PA         pressure drop, default 1 Pa
#   --mu PAS        viscosity, default 1e-3 Pa s
#   --solver N      FlowEngine.useSolver: 0 Gauss-Seidel, 3 Cholesky through Eigen/CHOLMOD
#                   (Yade's default), 4 CHOLMOD without Eigen
#   --maxmin        bounding planes at the grains' extreme coordinates instead of at the walls
# The last line printed is "RESULT {json}" (see README.md).
import json
import os
import sys
import time

import yade
from yade import utils
from yade.wrapper import FlowEngine, ForceResetter, Omega


def die(msg):
    sys.stderr.write("yade_permeability: " + msg + "\n")
    sys.exit(2)


# The packing reader is shared with the other peer scripts (packing_io.py beside this one).
sys.path.insert(0, os.path.dirname(os.path.abspath(sys.argv[0])))
from packing_io import read_packing  # noqa: E402


USAGE = ("usage: yade -j1 -n -x yade_permeability.py PACKING [--clamp on|off] [--dp PA] [--mu PAS] "
         "[--solver N] [--maxmin]")
argv = sys.argv[1:]
packing, clamp, dp, mu, solver, use_max_min = None, True, 1.0, 1e-3, 3, False
try:
    i = 0
    while i < len(argv):
        a = argv[i]
        if a == '--maxmin':
            use_max_min = True
        elif a in ('--clamp', '--dp', '--mu', '--solver'):
            if i + 1 >= len(argv):
                die(USAGE)
            v = argv[i + 1]
            i += 1
            if a == '--clamp':
                if v not in ('on', 'off'):
                    die("--clamp takes on or off")
                clamp = v == 'on'
            elif a == '--dp':
                dp = float(v)
            elif a == '--mu':
                mu = float(v)
            else:
                solver = int(v)
        elif a.startswith('--') or packing is not None:
            die(USAGE)
        else:
            packing = a
        i += 1
except ValueError as e:
    die("bad number: %s" % e)
if packing is None:
    die(USAGE)
if not (dp > 0 and mu > 0) or solver not in (0, 3, 4):
    die("need dP > 0, mu > 0 and --solver 0, 3 or 4")
try:
    grains, box = read_packing(packing)
except (OSError, ValueError) as e:
    die(str(e))

O = Omega()
if O.numThreads != 1:
    die("Yade runs %d threads; start it with 'yade -j1' (one core)" % O.numThreads)

# FlowEngine's default wallIds are 0..5 = xmin, xmax, ymin, ymax, zmin, zmax: walls first.
for axis in range(3):
    O.bodies.append(utils.wall(box[axis], axis=axis, sense=1))
    O.bodies.append(utils.wall(box[axis + 3], axis=axis, sense=-1))
O.bodies.append([utils.sphere((x, y, z), r, fixed=True) for (x, y, z, r) in grains])

flow = FlowEngine(
    boundaryUseMaxMin=[use_max_min] * 6,           # False: bounding planes at the walls
    bndCondIsPressure=[False, False, False, False, True, True],  # sides no-flux, z ends pressure
    bndCondValue=[0, 0, 0, 0, dp, 0],              # p = dP at zmin (id 4), 0 at zmax (id 5)
    viscosity=mu, permeabilityFactor=1.0, clampKValues=clamp, useSolver=solver,
    fluidBulkModulus=0.0,                          # incompressible: one steady solve
    meshUpdateInterval=-1, defTolerance=-1)        # never re-triangulate
O.engines = [ForceResetter(), flow]
O.dt = 1e-6  # used by FlowEngine's volume-rate update only; nothing moves
O.timingEnabled = True

t0 = time.perf_counter()
O.run(1, True)  # first FlowEngine step: build the pore network, assemble and solve for pressure
run_s = time.perf_counter() - t0
d = {}
for label, nsec, count in flow.timingDeltas.data:
    d[label] = d.get(label, 0.0) + 1e-9 * nsec
if 'Factorize + Solve' not in d:
    die("FlowEngine.timingDeltas has no 'Factorize + Solve' entry (got %s)" % sorted(d))
solve_s = d['Factorize + Solve']
geom_s = d.get('Position buffer', 0.0) + d.get('Triangulating', 0.0) + d.get('Update_Volumes', 0.0)

q_top = flow.getBoundaryFlux(5)      # > 0: fluid leaving through the top
q_bottom = flow.getBoundaryFlux(4)   # < 0: fluid entering through the bottom
q_sides = [flow.getBoundaryFlux(k) for k in range(4)]
if use_max_min:  # the flow domain is then the grains' bounding box, not the walls' box
    lo = [min(g[k] - g[3] for g in grains) for k in range(3)]
    hi = [max(g[k] + g[3] for g in grains) for k in range(3)]
else:
    lo, hi = box[:3], box[3:]
L = hi[2] - lo[2]
A = (hi[0] - lo[0]) * (hi[1] - lo[1])
K = q_top * mu * L / (A * dp)
vel = flow.averageVelocity()
print("INFO cells=%d clamp=%s (min/max K/Kmean %g/%g) solver=%d dP=%g mu=%g L=%.9e A=%.9e "
      "Q_top=%.9e Q_bottom=%.9e Q_sides=%s geometry_s=%.6f solve_s=%.6f run_s=%.6f "
      "p_mid=%.6g avg_velocity=(%.4g %.4g %.4g) bounds=%s"
      % (flow.nCells(), 'on' if clamp else 'off', flow.minKdivKmean, flow.maxKdivKmean,
         flow.useSolver, dp, mu, L, A, q_top, q_bottom, ' '.join('%.3g' % q for q in q_sides),
         geom_s, solve_s, run_s,
         flow.getPorePressure((0.5 * (box[0] + box[3]), 0.5 * (box[1] + box[4]), 0.5 * (box[2] + box[5]))),
         vel[0], vel[1], vel[2], 'maxmin' if use_max_min else 'walls'))
if not q_top > 0:
    die("no flow through the top (Q = %g)" % q_top)
result = dict(permeability_m2=K, flow_rate_m3_s=q_top, flow_rate_bottom_m3_s=q_bottom,
              clamped=clamp, cells=flow.nCells(), solve_s=solve_s, pore_geometry_s=geom_s,
              use_solver=flow.useSolver, dP=dp, mu=mu, L=L, A=A,
              bounds='maxmin' if use_max_min else 'walls', yade_version=yade.config.version)
print("RESULT " + json.dumps(result, sort_keys=True))
sys.stdout.flush()
