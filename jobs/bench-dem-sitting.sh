#!/usr/bin/env bash
# One benchmark sitting: swell-hpc's DEM benchmark and the two peers (Yade, LAMMPS) on the same
# compacted 3000-grain packing, the same time step and the same number of steps, one core each,
# interleaved (ours, Yade, LAMMPS, ours, ...) for REPEATS rounds, so that drift in the machine's speed
# hits all three alike. Prints the machine, then one RESULT line per code and round; report medians.
#   jobs/bench-dem-sitting.sh [STEPS] [REPEATS]        (defaults 20000, 3)
# Needs: cargo build --release; jobs/install-deps.sh --peers.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
steps=${1:-20000}
repeats=${2:-3}
bin=target/release/swell-hpc
packing=out/dry-packing/packing.txt
echo "# $(date -u +%FT%TZ) $(lscpu | sed -n 's/^Model name: *//p') ($(nproc) cores), $(uname -r)"
[[ -r $packing ]] || "$bin" cases/dry-packing.toml >/dev/null 2>&1
out=$(mktemp -d)
for ((round = 1; round <= repeats; round++)); do
  "$bin" bench cases/bench-dem.toml --steps "$steps" --out "$out" 2>/dev/null
  dt=$(python3 -c "import json,sys; print(json.load(open('$out/summary.json'))['time_step_s'])")
  python3 - "$out/summary.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
print(f"RESULT peer=swell-hpc version=0.1.0 grains={s['grains']} steps={s['steps']} seconds={s['wall_time_s']:.6f} "
      f"grain_steps_per_s={s['grain_steps_per_second']:.6e} contacts={s['contacts']} dt={s['time_step_s']:.6e}")
PY
  WARMUP=0 jobs/peers/run_peers.sh "$packing" "$steps" "$dt"
done
