# Peer benchmark: the swell-hpc DEM workload in Yade (Hertz-Mindlin, six fixed planar walls).
#
#   OMP_NUM_THREADS=1 yade -j1 -n -x jobs/peers/yade_bench.py PACKING [STEPS] [DT] [WARMUP]
#
# Yade (Debian 2023.02a) hands everything after the script name to the script as sys.argv[1:].
# PACKING: text file, one grain per line "x y z r" (SI), '#' comments, one "# box xmin ymin zmin
# xmax ymax zmax" header giving the six walls. STEPS default 20000, DT default 1e-4 s, WARMUP
# default 100. The last line printed is the machine-readable RESULT line (see README.md).
import math
import os
import sys
import time

import yade
from yade import utils
from yade.wrapper import (FrictMat, ForceResetter, InsertionSortCollider, Bo1_Sphere_Aabb,
                          Bo1_Wall_Aabb, InteractionLoop, Ig2_Sphere_Sphere_ScGeom,
                          Ig2_Wall_Sphere_ScGeom, Ip2_FrictMat_FrictMat_MindlinPhys,
                          Law2_ScGeom_MindlinPhys_Mindlin, NewtonIntegrator, PyRunner, Omega)

# Material and law (must match jobs/peers/lammps_bench.in and swell-hpc's benchmark case).
DENSITY = 1000.0          # kg/m^3
YOUNG = 10e3              # Pa
POISSON = 0.3
FRICTION_DEG = 5.5        # mu = tan(5.5 deg)
LOCAL_DAMPING = 0.2       # NewtonIntegrator (Cundall) local damping; no viscous damping
VERLET_DIST = float(os.environ.get('YADE_VERLET_DIST', '-0.1'))  # see the collider below


def die(msg):
    sys.stderr.write("yade_bench: " + msg + "\n")
    sys.exit(2)


# The packing reader is shared with the other peer scripts (packing_io.py beside this one).
sys.path.insert(0, os.path.dirname(os.path.abspath(sys.argv[0])))
from packing_io import read_packing  # noqa: E402


args = sys.argv[1:]
if not 1 <= len(args) <= 4:
    die("usage: yade -j1 -n -x yade_bench.py PACKING [STEPS] [DT] [WARMUP]")
packing = args[0]
steps = int(args[1]) if len(args) > 1 else 20000
dt = float(args[2]) if len(args) > 2 else 1.0e-4
warmup = int(args[3]) if len(args) > 3 else 100
if steps < 1 or warmup < 0 or not dt > 0:
    die("STEPS must be >= 1, WARMUP >= 0, DT > 0")

try:
    grains, box = read_packing(packing)
except (OSError, ValueError) as e:
    die(str(e))
n = len(grains)

O = Omega()
if O.numThreads != 1:
    die("Yade runs %d threads; start it with 'yade -j1' (one core)" % O.numThreads)
mat = O.materials.append(FrictMat(young=YOUNG, poisson=POISSON, density=DENSITY,
                                  frictionAngle=math.radians(FRICTION_DEG), label='grain'))
# Grains get ids 0..n-1, walls n..n+5: a grain-grain contact has both ids < n.
O.bodies.append([utils.sphere((x, y, z), r, material=mat) for (x, y, z, r) in grains])
for axis in range(3):
    O.bodies.append(utils.wall(box[axis], axis=axis, material=mat))
    O.bodies.append(utils.wall(box[axis + 3], axis=axis, material=mat))

samples = []  # (iteration, kinetic energy incl. rotation, grain-grain contacts)


def grain_contacts():
    return sum(1 for i in O.interactions if i.isReal and i.id1 < n and i.id2 < n)


def sample():
    samples.append((O.iter, utils.kineticEnergy(), grain_contacts()))


O.engines = [
    ForceResetter(),
    # verletDist < 0 is relative to the smallest radius: -0.1 enlarges each bound by 0.05 d, the
    # Yade counterpart of LAMMPS's neighbour skin of 0.1 d (lammps_bench.in). Yade's default,
    # -0.5, keeps more candidate pairs and ran ~30 % slower on the test packing.
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Wall_Aabb()], verletDist=VERLET_DIST),
    InteractionLoop(
        [Ig2_Sphere_Sphere_ScGeom(), Ig2_Wall_Sphere_ScGeom()],
        [Ip2_FrictMat_FrictMat_MindlinPhys()],
        [Law2_ScGeom_MindlinPhys_Mindlin()],
    ),
    NewtonIntegrator(damping=LOCAL_DAMPING, gravity=(0, 0, 0)),
    # Ten samples over the timed run, for the "nothing explodes" check; negligible cost.
    PyRunner(command='sample()', iterPeriod=max(1, steps // 10), initRun=False, dead=True,
             label='sampler'),
]
O.dt = dt

if warmup:
    O.run(warmup, True)
sample()
O.engines[-1].dead = False
t0 = time.perf_counter()
O.run(steps, True)
seconds = time.perf_counter() - t0
if samples[-1][0] != O.iter:
    sample()

ke = [s[1] for s in samples]
contacts = samples[-1][2]
finite = all(math.isfinite(v) for v in ke)
print("INFO peer=yade threads=%s verletDist=%g samples=%d warmup=%d dt=%g ke_start=%.6e ke_max=%.6e ke_end=%.6e "
      "contacts_start=%d contacts_per_grain=%.3f wall_contacts=%d"
      % (O.numThreads, O.engines[1].verletDist, len(samples), warmup, dt, ke[0], max(ke), ke[-1],
         samples[0][2], 2.0 * contacts / n,
         sum(1 for i in O.interactions if i.isReal and (i.id1 >= n) != (i.id2 >= n))))
if not finite:
    die("kinetic energy is not finite: the run blew up")
print("RESULT peer=yade version=%s grains=%d steps=%d seconds=%.6f grain_steps_per_s=%.6e contacts=%d"
      % (yade.config.version, n, steps, seconds, n * steps / seconds, contacts))
sys.stdout.flush()
