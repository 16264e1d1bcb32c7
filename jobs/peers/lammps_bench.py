#!/usr/bin/env python3
"""Peer benchmark driver: the swell-hpc DEM workload in LAMMPS (serial, one core).

    lammps_bench.py PACKING [STEPS] [DT] [WARMUP]        (defaults 20000, 1.0e-4 s, 100)

Converts PACKING (see packing_to_lammps.py) into a temporary directory, runs
`lmp -in lammps_bench.in` there as a single process without mpirun (LAMMPS's MPI singleton)
with OMP_NUM_THREADS=1, and prints an INFO line and, last, the machine-readable line
  RESULT peer=lammps version=... grains=N steps=S seconds=T grain_steps_per_s=V contacts=C
where T is LAMMPS's own "Loop time" of the timed run. The lmp binary is $LMP, else `lmp`.
Keep the LAMMPS log with --keep DIR. Standard library only.
"""
import argparse
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.dont_write_bytecode = True  # keep the repo free of __pycache__
import packing_to_lammps  # noqa: E402


def die(msg, code=2):
    sys.stderr.write("lammps_bench: %s\n" % msg)
    sys.exit(code)


def parse_log(text, steps):
    m = re.search(r"^LAMMPS \((.+?)\)\s*$", text, re.M)
    version = re.sub(r"\s+", "", m.group(1)) if m else "unknown"
    loops = re.findall(r"^Loop time of (\S+) on (\d+) procs for (\d+) steps with (\d+) atoms", text, re.M)
    if len(loops) < 1:
        die("no 'Loop time' line in the LAMMPS log")
    seconds, procs, nsteps, natoms = loops[-1]
    if int(nsteps) != steps:
        die("last run has %s steps, expected %d" % (nsteps, steps))
    threads = re.findall(r"with (\d+) MPI tasks x (\d+) OpenMP threads", text)
    stat = re.search(r"^PEERSTAT version=(\S+) contacts=(\S+) ke_total=(\S+)", text, re.M)
    if not stat:
        die("no PEERSTAT line in the LAMMPS log")
    # Thermo rows of the last run: "step ke erot ke_total contacts".
    blocks = text.split("Step KinEng c_erot v_ke_total v_contacts")
    rows = []
    for line in blocks[-1].splitlines()[1:]:
        w = line.split()
        if len(w) != 5 or not w[0].isdigit():
            break
        rows.append([float(v) for v in w])
    return dict(version=version, seconds=float(seconds), procs=int(procs), atoms=int(natoms),
                tasks_threads=threads[-1] if threads else ("?", "?"),
                contacts=int(round(float(stat.group(2)))), rows=rows)


def main():
    ap = argparse.ArgumentParser(description="LAMMPS peer benchmark (see README.md)")
    ap.add_argument("packing")
    ap.add_argument("steps", nargs="?", type=int, default=20000)
    ap.add_argument("dt", nargs="?", type=float, default=1.0e-4)
    ap.add_argument("warmup", nargs="?", type=int, default=100)
    ap.add_argument("--keep", metavar="DIR", help="keep data file and LAMMPS log in DIR")
    ap.add_argument("--procs", type=int, default=1,
                    help="MPI ranks (default 1: a single process; N > 1 runs under mpirun -n N, for scaling)")
    a = ap.parse_args()
    if a.steps < 1 or a.warmup < 0 or not a.dt > 0:
        die("STEPS must be >= 1, WARMUP >= 0, DT > 0")
    lmp = shutil.which(os.environ.get("LMP", "lmp"))
    if not lmp:
        die("LAMMPS executable '%s' not found (apt-get install lammps)" % os.environ.get("LMP", "lmp"), 3)

    work = a.keep or tempfile.mkdtemp(prefix="lammps_bench.")
    os.makedirs(work, exist_ok=True)
    try:
        prefix = os.path.join(work, "packing")
        try:
            n, _ = packing_to_lammps.convert(a.packing, prefix)
        except (OSError, ValueError) as e:
            die(str(e))
        log = os.path.join(work, "log.lammps")
        launch = [] if a.procs == 1 else ["mpirun", "--bind-to", "core", "-n", str(a.procs)]
        cmd = launch + [lmp, "-nocite", "-in", os.path.join(HERE, "lammps_bench.in"), "-log", log,
               "-screen", "none",
               "-var", "data", prefix + ".data", "-var", "geom", prefix + ".geom.in",
               "-var", "steps", str(a.steps), "-var", "dt", repr(a.dt),
               "-var", "warmup", str(a.warmup)]
        env = dict(os.environ, OMP_NUM_THREADS="1")
        p = subprocess.run(cmd, cwd=work, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           universal_newlines=True)
        text = open(log).read() if os.path.exists(log) else ""
        if p.returncode != 0 or "ERROR" in text:
            sys.stderr.write(p.stdout[-4000:] + "\n" + text[-4000:] + "\n")
            die("lmp failed (exit %d)" % p.returncode)
        r = parse_log(text, a.steps)
        if r["procs"] != a.procs or r["tasks_threads"] != (str(a.procs), "1"):
            die("LAMMPS did not run on %d core(s): %d procs, tasks x threads %s"
                % (a.procs, r["procs"], "x".join(r["tasks_threads"])))
        if r["atoms"] != n:
            die("LAMMPS ended with %d atoms, the packing has %d (grains lost)" % (r["atoms"], n))
        ke = [row[3] for row in r["rows"]]
        if not ke or not all(math.isfinite(v) for v in ke):
            die("kinetic energy missing or not finite: the run blew up")
        print("INFO peer=lammps procs=%d threads=%s samples=%d warmup=%d dt=%g ke_start=%.6e "
              "ke_max=%.6e ke_end=%.6e contacts_start=%d contacts_per_grain=%.3f"
              % (r["procs"], r["tasks_threads"][1], len(ke), a.warmup, a.dt, ke[0], max(ke), ke[-1],
                 int(r["rows"][0][4]), 2.0 * r["contacts"] / n))
        print("RESULT peer=lammps version=%s grains=%d steps=%d seconds=%.6f grain_steps_per_s=%.6e "
              "contacts=%d" % (r["version"], n, a.steps, r["seconds"], n * a.steps / r["seconds"],
                               r["contacts"]))
    finally:
        if not a.keep:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
