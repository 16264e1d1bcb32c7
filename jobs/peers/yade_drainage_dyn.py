# Peer: dynamic (IMPES, pore-unit assembly) primary drainage with Yade's TwoPhaseFlowEngine
# (actionTPF) on a fixed packing; times the flow steps.
#
#   OMP_NUM_THREADS=1 yade -j1 -n -x jobs/peers/yade_drainage_dyn.py PACKING [STEPS]
#       [--suction PA] [--initial-pc PA] [--entry-method 1|2|3] [--entry-correction C]
#       [--mu PAS] [--gamma N_PER_M] [--dt0 S|engine] [--maxmin]
#
# PACKING: text file, one grain per line "x y z r" (SI), '#' comments, one "# box xmin ymin zmin
# xmax ymax zmax" header giving the six walls; z is the vertical axis. Air reservoir (p = 0) at the
# top (z max), water reservoir at the bottom (z min) at p = -suction, the four sides closed. The
# pore units start saturated at p = -initial-pc; the units next to the air get an interface.
#   STEPS               timed TPF steps after the initialisation call, default 100
#   --suction PA        default 2000: water reservoir pressure -2000 Pa
#   --initial-pc PA     TwoPhaseFlowEngine.initialPC, default 1000 (below the quasi-static
#                       breakthrough pc of the test packing, about 1280 Pa)
#   --entry-method N    entryPressureMethod: 1 MS-P throat radius (Yade's default), 2 inscribed
#                       circle, 3 area-equivalent circle; default 1
#   --entry-correction C  entryMethodCorrection, entry pressure C*gamma/r; default 2 (Yade's
#                       default 1 stops the engine at initialisation on our packing, see README.md)
#   --mu PAS            viscosity, default 1e-3 (the engine's own default is 1.0)
#   --gamma N_PER_M     surface tension, default 0.0728
#   --dt0 S|engine      time step of the first timed step, default 1e-9 s; the engine picks all
#                       later ones. "engine": keep the step the engine derives from its first solve
#   --maxmin            bounding planes at the grains' extreme coordinates instead of at the walls
# The last line printed is "RESULT {json}" (see README.md). Exit status 1 if the engine stops
# (stopSimulation) in its first call.
#
# The packing is loaded with its z axis on Yade's y axis, Yade (X, Y, Z) = (x, z, y), as in
# yade_drainage_qs.py: the engine's initialisation is shared with the quasi-static model, which
# takes the reservoirs from the boundaries 2 (ymin) and 3 (ymax).
import atexit
import json
import math
import os
import shutil
import sys
import tempfile
import time

import yade
from yade import utils
from yade.wrapper import Omega, TwoPhaseFlowEngine


def die(msg, status=2):
    sys.stderr.write("yade_drainage_dyn: " + msg + "\n")
    sys.exit(status)


def median(v):
    s = sorted(v)
    m = len(s) // 2
    return s[m] if len(s) % 2 else 0.5 * (s[m - 1] + s[m])


def emit(line):
    """Prints a line at the start of a line: the engine's C++ messages often end without a newline."""
    sys.stdout.write("\n" + line + "\n")
    sys.stdout.flush()


# The packing reader is shared with the other peer scripts (packing_io.py beside this one).
sys.path.insert(0, os.path.dirname(os.path.abspath(sys.argv[0])))
from packing_io import read_packing  # noqa: E402

USAGE = ("usage: yade -j1 -n -x yade_drainage_dyn.py PACKING [STEPS] [--suction PA] [--initial-pc PA] "
         "[--entry-method N] [--entry-correction C] [--mu PAS] [--gamma N_PER_M] [--dt0 S|engine] [--maxmin]")
argv = sys.argv[1:]
pos = []
opt = {'--suction': 2000.0, '--initial-pc': 1000.0, '--entry-method': 1, '--entry-correction': 2.0,
       '--mu': 1e-3, '--gamma': 0.0728, '--dt0': 1e-9}
use_max_min = False
try:
    i = 0
    while i < len(argv):
        a = argv[i]
        if a == '--maxmin':
            use_max_min = True
        elif a in opt:
            if i + 1 >= len(argv):
                die(USAGE)
            v = argv[i + 1]
            i += 1
            if a == '--entry-method':
                opt[a] = int(v)
            elif a == '--dt0' and v == 'engine':
                opt[a] = None
            else:
                opt[a] = float(v)
        elif a.startswith('--'):
            die(USAGE)
        else:
            pos.append(a)
        i += 1
    if not 1 <= len(pos) <= 2:
        die(USAGE)
    packing = pos[0]
    steps = int(pos[1]) if len(pos) > 1 else 100
except ValueError as e:
    die("bad number: %s" % e)
suction, pc0, method = opt['--suction'], opt['--initial-pc'], opt['--entry-method']
correction, mu, gamma, dt0 = opt['--entry-correction'], opt['--mu'], opt['--gamma'], opt['--dt0']
if steps < 1 or method not in (1, 2, 3) or not (mu > 0 and gamma > 0 and correction > 0) or \
        (dt0 is not None and not dt0 > 0):
    die("need STEPS >= 1, --entry-method 1, 2 or 3, and --mu, --gamma, --entry-correction, --dt0 > 0")
try:
    grains, box = read_packing(packing)
except (OSError, ValueError) as e:
    die(str(e))

# The engine writes side files into the working directory (k_stdev.txt from the permeability
# statistics, <modelRunName>-distributionIn*.txt from the merging): run it in a temporary one.
workdir = tempfile.mkdtemp(prefix='yade_drainage_dyn.')
caller_dir = os.getcwd()
os.chdir(workdir)


def cleanup():
    os.chdir(caller_dir)
    shutil.rmtree(workdir, ignore_errors=True)


atexit.register(cleanup)

O = Omega()
if O.numThreads != 1:
    die("Yade runs %d threads; start it with 'yade -j1' (one core)" % O.numThreads)


def to_yade(x, y, z):
    """Our (x, y, z), z vertical, to Yade's (X, Y, Z) = (x, z, y), Y vertical."""
    return (x, z, y)


# Walls first (ids 0..5 = xmin, xmax, ymin, ymax, zmin, zmax of Yade's axes = the default wallIds).
lo, hi = to_yade(*box[:3]), to_yade(*box[3:])
for axis in range(3):
    O.bodies.append(utils.wall(lo[axis], axis=axis, sense=1))
    O.bodies.append(utils.wall(hi[axis], axis=axis, sense=-1))
O.bodies.append([utils.sphere(to_yade(x, y, z), r, fixed=True) for (x, y, z, r) in grains])
BOTTOM, TOP = 2, 3

flow = TwoPhaseFlowEngine(
    dead=True,                                     # driven from Python by actionTPF()
    boundaryUseMaxMin=[use_max_min] * 6,
    bndCondIsPressure=[False, False, True, True, False, False],
    bndCondIsWaterReservoir=[False, False, True, False, False, False],  # bottom water, top air
    bndCondValue=[0, 0, -suction, 0, 0, 0],        # p_water = -suction, p_air = 0
    surfaceTension=gamma, viscosity=mu, initialPC=pc0,
    entryPressureMethod=method, entryMethodCorrection=correction,
    drainageFirst=True, primaryTPF=True,           # primary drainage from full saturation
    deformation=False, swelling=False, remesh=False,  # rigid packing
    getQuantitiesUpdateCont=False,                 # default: macro quantities every 100 steps only
    meshUpdateInterval=-1, defTolerance=-1)
O.engines = [flow]
O.dt = 1e-6  # overwritten by the engine

settings = dict(suction_Pa=suction, initialPC=flow.initialPC, entryPressureMethod=flow.entryPressureMethod,
                entryMethodCorrection=flow.entryMethodCorrection, surfaceTension=flow.surfaceTension,
                viscosity=flow.viscosity, dt0=('engine' if dt0 is None else dt0),
                maximumRatioPoreThroatoverPoreBody=flow.maximumRatioPoreThroatoverPoreBody,
                safetyFactorTimeStep=flow.safetyFactorTimeStep, truncationPrecision=flow.truncationPrecision,
                fractionMinSaturationInvasion=flow.fractionMinSaturationInvasion,
                boundaryUseMaxMin=use_max_min)
print("INFO settings %s axes: yade(X,Y,Z)=packing(x,z,y); bottom(zmin)=yade id %d water reservoir "
      "p=%g Pa, top(zmax)=yade id %d air reservoir p=0, sides closed"
      % (json.dumps(settings, sort_keys=True), BOTTOM, -suction, TOP))
sys.stdout.flush()


def saturation():
    """Sw = sum(s V) / sum(V) over the real (non-fictitious) cells, after copying each pore unit's
    state to its member cells; equals the engine's waterSaturation (checked)."""
    flow.copyPoreDataToCells()
    w = v = 0.0
    for c in range(flow.nCells()):
        if flow.getCellIsFictious(c):
            continue
        vc = flow.getCellVoidVolume(c)
        v += vc
        w += vc * flow.getCellSaturation(c)
    return w / v, v


# First call: triangulation, throat/body radii, merging of cells into pore units, residual
# saturations, initial and boundary conditions, pore network lists, one solve with dt = 1e-20 and
# no capacitance. In the same call actionTPF() then makes one ordinary step with the dt that this
# solve produced; with --dt0 S that step's solve is switched off (solvePressureSwitch) and the first
# timed step uses dt0 instead.
flow.solvePressureSwitch = dt0 is None
t_start = time.perf_counter()
flow.actionTPF()
init_s = time.perf_counter() - t_start
flow.solvePressureSwitch = True
units = flow.numberOfPores
n = flow.nCells()
n_fict = sum(1 for c in range(n) if flow.getCellIsFictious(c))
census = dict(cells=n, real_cells=n - n_fict, fictitious_cells=n_fict, pore_units=units,
              merged_units=flow.maxIDMergedCells)
emit("INFO init_s=%.3f %s engine_dt_after_init=%.6g O.time=%.6g stopSimulation=%s"
     % (init_s, " ".join("%s=%d" % kv for kv in sorted(census.items())), O.dt, O.time, flow.stopSimulation))
base = dict(settings=settings, grains=len(grains), bounds='maxmin' if use_max_min else 'walls',
            threads=O.numThreads, yade_version=yade.config.version, init_s=init_s, **census)
if flow.stopSimulation:
    emit("INFO the engine set stopSimulation in its first call (the initialisation, plus the first "
         "step with --dt0 engine), so every later actionTPF() does nothing. Its messages are above: "
         "'entry saturation error!' = a throat's entry saturation outside [0, 1] "
         "(calculateResidualSaturation); 'NO dt found!' = no time-step candidate")
    emit("RESULT " + json.dumps(dict(base, status='stopped_at_init', steps_done=0), sort_keys=True))
    sys.exit(1)
sw0, void = saturation()
if dt0 is not None:
    O.dt = dt0

walls, dts = [], []
stopped_at = None
for k in range(steps):
    dt = O.dt  # the step that actionTPF() will use; it sets the next one at its end
    t0 = time.perf_counter()
    flow.actionTPF()
    walls.append(time.perf_counter() - t0)
    dts.append(dt)
    if k % 10 == 0 or k == steps - 1:
        emit("INFO step=%d wall_s=%.4f dt=%.4g sim_time=%.6g next_dt=%.4g"
             % (k, walls[-1], dt, math.fsum(dts), O.dt))
    if flow.stopSimulation:
        stopped_at = k
        emit("INFO the engine set stopSimulation at step %d ('NO dt found' or another error above)" % k)
        break
total_s = time.perf_counter() - t_start
sw1, _ = saturation()
sim_time = math.fsum(dts)
step_s = math.fsum(walls)
emit("INFO Sw %.6f -> %.6f (engine waterSaturation from its last getQuantities at iterationTPF=%d: %.6f) "
      "void_volume=%.6e m3 dt min/median/max=%.3g/%.3g/%.3g s O.time=%.6g"
     % (sw0, sw1, flow.iterationTPF // 100 * 100, flow.waterSaturation, void, min(dts), median(dts),
        max(dts), O.time))
result = dict(base, status='ok' if stopped_at is None else 'stopped', steps=steps, steps_done=len(walls),
              mean_step_s=step_s / len(walls), median_step_s=median(walls), min_step_s=min(walls),
              max_step_s=max(walls), steps_s=step_s, total_s=total_s, sim_time_s=sim_time,
              engine_time_s=O.time, dt_min_s=min(dts), dt_median_s=median(dts), dt_max_s=max(dts),
              wall_s_per_simulated_ms=(step_s / sim_time * 1e-3) if sim_time > 0 else None,
              Sw_initial=sw0, Sw_final=sw1, void_volume_m3=void, stopped_at=stopped_at)
emit("RESULT " + json.dumps(result, sort_keys=True))
