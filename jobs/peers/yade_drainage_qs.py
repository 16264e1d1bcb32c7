# Peer: quasi-static primary drainage with Yade's TwoPhaseFlowEngine (invasion percolation with
# trapping) on a fixed packing, giving the pc-Sw curve.
#
#   OMP_NUM_THREADS=1 yade -j1 -n -x jobs/peers/yade_drainage_qs.py PACKING [--out CSV]
#       [--dpc PA] [--gamma N_PER_M] [--maxmin]
#
# PACKING: text file, one grain per line "x y z r" (SI), '#' comments, one "# box xmin ymin zmin
# xmax ymax zmax" header giving the six walls; z is the vertical axis. Air reservoir at the top
# (z max), water reservoir at the bottom (z min), the four sides closed. The packing starts fully
# saturated; the capillary pressure pc = p_air - p_water is raised until no more pore can drain.
#   --out CSV   write the curve to CSV (columns below) instead of printing CURVE lines
#   --dpc PA    raise pc in fixed steps of PA pascal; default: the engine's own sequence, i.e. each
#               step sets pc just above getMinDrainagePc(), the lowest entry pc of the front
#   --gamma     surface tension, default 0.0728 N/m
#   --maxmin    bounding planes at the grains' extreme coordinates instead of at the walls
# Curve columns: step, pc_Pa, pc_R_over_gamma (R = mean grain radius), Sw (getSaturation(False):
# real cells only), Sw_incl_side (getSaturation(True): also the cells touching a side wall).
# The last line printed is "RESULT {json}" (see README.md).
#
# Yade's quasi-static invasion code takes the water reservoir from boundary 2 (ymin) and the air
# reservoir from boundary 3 (ymax), whatever bndCondIsWaterReservoir says, so the packing is loaded
# with its z axis on Yade's y axis: Yade (X, Y, Z) = (x, z, y). See README.md.
import json
import math
import os
import sys
import time

import yade
from yade import utils
from yade.wrapper import Omega, TwoPhaseFlowEngine


def die(msg):
    sys.stderr.write("yade_drainage_qs: " + msg + "\n")
    sys.exit(2)


# The packing reader is shared with the other peer scripts (packing_io.py beside this one).
sys.path.insert(0, os.path.dirname(os.path.abspath(sys.argv[0])))
from packing_io import read_packing  # noqa: E402

USAGE = ("usage: yade -j1 -n -x yade_drainage_qs.py PACKING [--out CSV] [--dpc PA] [--gamma N_PER_M] "
         "[--maxmin]")
argv = sys.argv[1:]
packing, out, dpc, gamma, use_max_min = None, None, None, 0.0728, False
try:
    i = 0
    while i < len(argv):
        a = argv[i]
        if a == '--maxmin':
            use_max_min = True
        elif a in ('--out', '--dpc', '--gamma'):
            if i + 1 >= len(argv):
                die(USAGE)
            v = argv[i + 1]
            i += 1
            if a == '--out':
                out = v
            elif a == '--dpc':
                dpc = float(v)
            else:
                gamma = float(v)
        elif a.startswith('--') or packing is not None:
            die(USAGE)
        else:
            packing = a
        i += 1
except ValueError as e:
    die("bad number: %s" % e)
if packing is None:
    die(USAGE)
if not gamma > 0 or (dpc is not None and not dpc > 0):
    die("need --gamma > 0 and --dpc > 0")
try:
    grains, box = read_packing(packing)
except (OSError, ValueError) as e:
    die(str(e))
r_mean = sum(g[3] for g in grains) / len(grains)

O = Omega()
if O.numThreads != 1:
    die("Yade runs %d threads; start it with 'yade -j1' (one core)" % O.numThreads)


def to_yade(x, y, z):
    """Our (x, y, z), z vertical, to Yade's (X, Y, Z) = (x, z, y), Y vertical."""
    return (x, z, y)


# Walls first, in the order xmin, xmax, ymin, ymax, zmin, zmax of Yade's axes, so that they get the
# ids 0..5 = the engine's default wallIds. Yade's ymin (id 2) is our z min, the bottom.
lo, hi = to_yade(*box[:3]), to_yade(*box[3:])
for axis in range(3):
    O.bodies.append(utils.wall(lo[axis], axis=axis, sense=1))
    O.bodies.append(utils.wall(hi[axis], axis=axis, sense=-1))
O.bodies.append([utils.sphere(to_yade(x, y, z), r, fixed=True) for (x, y, z, r) in grains])
BOTTOM, TOP = 2, 3

flow = TwoPhaseFlowEngine(
    dead=True,                                     # driven from Python, never by O.run
    boundaryUseMaxMin=[use_max_min] * 6,           # False: bounding planes at the walls
    bndCondIsPressure=[False, False, True, True, False, False],        # bottom, top: reservoirs
    bndCondIsWaterReservoir=[False, False, True, False, False, False],  # bottom water, top air
    bndCondValue=[0.0] * 6,                        # p_water = p_air = 0 at the start
    surfaceTension=gamma,
    isPhaseTrapped=True,       # invasion1(): water cut off from the bottom reservoir stays
    drainageFirst=True,        # start fully saturated (primary drainage)
    isDrainageActivated=True, isImbibitionActivated=False,
    isInvadeBoundary=True,     # default: the cells touching a side wall can drain
    recursiveInvasion=True,    # default: one invasion() drains everything reachable at that pc
    meshUpdateInterval=-1, defTolerance=-1)
O.engines = [flow]
O.dt = 1e-6  # not used: nothing moves and no flow is solved

settings = dict(entryPressureMethod=flow.entryPressureMethod,
                entryMethodCorrection=flow.entryMethodCorrection,
                surfaceTension=flow.surfaceTension, isPhaseTrapped=flow.isPhaseTrapped,
                isInvadeBoundary=flow.isInvadeBoundary, recursiveInvasion=flow.recursiveInvasion,
                useFastInvasion=flow.useFastInvasion, boundaryUseMaxMin=use_max_min)
print("INFO settings %s axes: yade(X,Y,Z)=packing(x,z,y); bottom(zmin)=yade id %d water reservoir, "
      "top(zmax)=yade id %d air reservoir, sides closed"
      % (json.dumps(settings, sort_keys=True), BOTTOM, TOP))
sys.stdout.flush()

t_start = time.perf_counter()
flow.initialization()  # triangulation, throat (MS-P) and body radii, volumes, reservoirs
t_init = time.perf_counter() - t_start

# Cell census (untimed in the loop, but inside the total wall time; it is a cheap Python loop).
n = flow.nCells()
fict = [flow.getCellIsFictious(i) for i in range(n)]
pimp = [flow.getCellPImposed(i) for i in range(n)]
n_fict = sum(fict)
n_res = sum(pimp)
n_res_bottom = sum(1 for i in range(n) if pimp[i] and flow.getCellIsWRes(i))
n_res_top = sum(1 for i in range(n) if pimp[i] and flow.getCellIsNWRes(i))
census = dict(cells=n, real_cells=n - n_fict, fictitious_cells=n_fict, reservoir_cells=n_res,
              reservoir_cells_bottom=n_res_bottom, reservoir_cells_top=n_res_top,
              side_cells=n_fict - n_res)
print("INFO " + " ".join("%s=%d" % kv for kv in sorted(census.items())))
sys.stdout.flush()

s0 = flow.getSaturation(False)
first_pc = flow.getMinDrainagePc()  # lowest entry pc of the initial front (the top layer)
curve = [(0, 0.0, s0, flow.getSaturation(True))]
t_loop = time.perf_counter()
step = 0
pc = 0.0
while True:
    pc_min = flow.getMinDrainagePc()  # 0 when no water-reservoir pore touches the air any more
    if pc_min <= 0:
        break
    if dpc is None:
        pc = pc_min * (1 + 1e-9)  # the engine's test is strict: pc - entry > 0
    else:
        pc += dpc  # fixed increments; steps where nothing drains are recorded too
    step += 1
    flow.bndCondValue = [0, 0, -pc, 0, 0, 0]  # p_water = -pc at the bottom, p_air = 0 at the top
    flow.invasion()
    curve.append((step, pc, flow.getSaturation(False), flow.getSaturation(True)))
t_end = time.perf_counter()
drain_s = t_end - t_loop
total_s = t_end - t_start

# Final state of the real cells.
trapped = sum(1 for i in range(n) if not fict[i] and flow.getCellIsTrapW(i))
wres = sum(1 for i in range(n) if not fict[i] and flow.getCellIsWRes(i))
air = sum(1 for i in range(n) if not fict[i] and flow.getCellSaturation(i) == 0.0)

scale = r_mean / gamma
rows = [(k, p, p * scale, s, s2) for (k, p, s, s2) in curve]
header = "step,pc_Pa,pc_R_over_gamma,Sw,Sw_incl_side"
if out:
    with open(out, 'w') as fh:
        fh.write(header + "\n")
        for r in rows:
            fh.write("%d,%.9g,%.9g,%.9g,%.9g\n" % r)
else:
    print("CURVE " + header)
    for r in rows:
        print("CURVE %d,%.9g,%.9g,%.9g,%.9g" % r)


def pc_at(sw_target):
    """pc where the piecewise-linear curve (pc_k, Sw_k) first reaches sw_target, and the pc of the
    step that first took Sw to or below it (the staircase value)."""
    for (k0, p0, s0_, _), (k1, p1, s1, _) in zip(curve, curve[1:]):
        if s1 <= sw_target < s0_:
            return p0 + (p1 - p0) * (s0_ - sw_target) / (s0_ - s1), p1
    return float('nan'), float('nan')


pc_half, pc_half_step = pc_at(0.5)
sw_res = curve[-1][2]
# Breakthrough: the step with the largest single drop of Sw (the percolation jump).
jump = max(range(1, len(curve)), key=lambda k: curve[k - 1][2] - curve[k][2]) if len(curve) > 1 else 0
print("INFO curve points=%d first_pc=%.6g Pa (%.4f) largest_jump: pc=%.6g Pa (%.4f) Sw %.4f -> %.4f; "
      "final_pc=%.6g Pa (%.4f); end state of the %d real cells: air=%d trapped_water=%d "
      "water_connected_to_bottom=%d; init_s=%.3f drainage_s=%.3f total_s=%.3f"
      % (len(curve), first_pc, first_pc * scale, curve[jump][1], curve[jump][1] * scale,
         curve[jump - 1][2], curve[jump][2], curve[-1][1], curve[-1][1] * scale, n - n_fict,
         air, trapped, wres, t_init, drain_s, total_s))
result = dict(pc_at_Sw05_Pa=pc_half, pc_at_Sw05_R_over_gamma=pc_half * scale,
              pc_at_Sw05_step_Pa=pc_half_step, residual_Sw=sw_res,
              residual_Sw_incl_side=curve[-1][3], final_pc_Pa=curve[-1][1],
              final_pc_R_over_gamma=curve[-1][1] * scale, first_entry_pc_Pa=first_pc,
              breakthrough_pc_Pa=curve[jump][1], invasion_steps=step, mode='dpc' if dpc else 'minpc',
              dpc_Pa=dpc, mean_radius_m=r_mean, gamma_N_per_m=gamma, init_s=t_init,
              drainage_s=drain_s, total_s=total_s, trapped_real_cells=trapped, out=out,
              grains=len(grains), bounds='maxmin' if use_max_min else 'walls',
              threads=O.numThreads, yade_version=yade.config.version, **census)
result.update(entry_pressure_method=flow.entryPressureMethod)
print("RESULT " + json.dumps(result, sort_keys=True))
sys.stdout.flush()
