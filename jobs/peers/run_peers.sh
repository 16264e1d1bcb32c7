#!/usr/bin/env bash
# Peer benchmarks: the swell-hpc DEM workload in Yade and in LAMMPS, one after the other, one core.
#   jobs/peers/run_peers.sh PACKING [STEPS] [DT]          (defaults: 20000 steps, 1.0e-4 s)
# RESULT lines go to stdout (one per peer), INFO lines (energy, contact checks) and errors to stderr.
# Environment: WARMUP (default 100 steps), YADE (default yade), LMP (default lmp),
# YADE_VERLET_DIST (default -0.1, see yade_bench.py).
# Exit status: 0 both peers ran; 3 a peer is not installed (the other one still runs); 1 a peer failed;
# 2 bad usage.
set -uo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
if (($# < 1 || $# > 3)); then
  echo "usage: $0 PACKING [STEPS] [DT]" >&2
  exit 2
fi
packing=$1 steps=${2:-20000} dt=${3:-1.0e-4} warmup=${WARMUP:-100}
yade=${YADE:-yade}
export LMP=${LMP:-lmp}
if [[ ! -r $packing ]]; then
  echo "run_peers: cannot read packing '$packing'" >&2
  exit 2
fi
export OMP_NUM_THREADS=1
status=0
tmp=$(mktemp -d -t run_peers.XXXXXX)
trap 'rm -rf "$tmp"' EXIT
log=$tmp/peer.log
# Yade embeds IPython, which would otherwise create ~/.ipython: keep its profile in the temp dir.
export IPYTHONDIR=${IPYTHONDIR:-$tmp/ipython}

if command -v "$yade" >/dev/null 2>&1; then
  # Yade passes the words after the script name to it as sys.argv[1:].
  if "$yade" -j1 -n -x "$here/yade_bench.py" "$packing" "$steps" "$dt" "$warmup" </dev/null >"$log" 2>&1 &&
    grep -q '^RESULT peer=yade ' "$log"; then
    grep '^INFO ' "$log" >&2
    grep '^RESULT ' "$log"
  else
    echo "run_peers: the Yade benchmark failed; last lines of its output:" >&2
    tail -n 20 "$log" >&2
    status=1
  fi
else
  echo "run_peers: peer missing: '$yade' not found (install with jobs/install-deps.sh --peers)" >&2
  status=3
fi

if ! command -v "$LMP" >/dev/null 2>&1; then
  echo "run_peers: peer missing: '$LMP' not found (install with jobs/install-deps.sh --peers)" >&2
  status=3
elif ! command -v python3 >/dev/null 2>&1; then
  echo "run_peers: python3 not found (needed by lammps_bench.py)" >&2
  status=1
elif python3 "$here/lammps_bench.py" "$packing" "$steps" "$dt" "$warmup" </dev/null >"$log" 2>&1 &&
  grep -q '^RESULT peer=lammps ' "$log"; then
  grep '^INFO ' "$log" >&2
  grep '^RESULT ' "$log"
else
  echo "run_peers: the LAMMPS benchmark failed; last lines of its output:" >&2
  tail -n 20 "$log" >&2
  ((status == 0)) && status=1
fi
exit "$status"
