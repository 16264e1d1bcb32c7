#!/usr/bin/env bash
# Strong scaling 1 -> 2 ranks on this machine: the 3000-bead packing and the 30000-bead bed,
# swell-hpc and (if installed) LAMMPS on the same packings, interleaved for REPEATS rounds, and the
# machine's own ceiling: two independent one-rank runs at once, one per core (CEILING lines). Their
# speed against a one-rank run alone is the best efficiency any code can reach on this machine
# that day (shared caches, memory bandwidth, the host's scheduling of the VM's cores).
# Prints one line per run; report medians.
#   jobs/scaling-local.sh [REPEATS]            (default 3)
# Needs out/dry-packing/packing.txt and out/bed-30k/packing.txt (run those cases first).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
repeats=${1:-3}
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
bin=target/release/swell-hpc
echo "# $(date -u +%FT%TZ) $(lscpu | sed -n 's/^Model name: *//p') ($(nproc) cores)"
for ((round = 1; round <= repeats; round++)); do
  for spec in "cases/bench-dem.toml 20000 out/dry-packing/packing.txt" "cases/bench-dem-30k.toml 3000 out/bed-30k/packing.txt"; do
    read -r case steps packing <<<"$spec"
    for n in 1 2; do
      out=$(mktemp -d)
      mpirun --bind-to core -n "$n" "$bin" bench "$case" --steps "$steps" --out "$out" 2>/dev/null
      python3 - "$out/summary.json" "$case" "$n" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
t = s["stage_times_s"]
print(f"SCALING code=swell-hpc case={sys.argv[2]} ranks={sys.argv[3]} grains={s['grains']} steps={s['steps']} wall_s={s['wall_time_s']:.4f} "
      f"grain_steps_per_s={s['grain_steps_per_second']:.4e} halo_s_per_step={s['halo_time_per_step_s']:.3e} "
      f"reduce_s={t['reduce']:.3f} ghosts={s['ghosts']} per_rank={s['grains_per_rank']}")
PY
      dt=$(python3 -c "import json;print(json.load(open('$out/summary.json'))['time_step_s'])")
      if [[ $n == 1 ]]; then
        c0=$(mktemp -d) c1=$(mktemp -d)
        taskset -c 0 "$bin" bench "$case" --steps "$steps" --out "$c0" 2>/dev/null &
        taskset -c 1 "$bin" bench "$case" --steps "$steps" --out "$c1" 2>/dev/null
        wait
        python3 - "$out/summary.json" "$c0/summary.json" "$c1/summary.json" "$case" <<'PY'
import json, sys
alone, *pair = (json.load(open(p))["grain_steps_per_second"] for p in sys.argv[1:4])
print(f"CEILING code=swell-hpc case={sys.argv[4]} alone_grain_steps_per_s={alone:.4e} "
      f"concurrent_grain_steps_per_s={pair[0]:.4e},{pair[1]:.4e} ceiling={sum(pair) / (2 * alone):.3f}")
PY
        rm -rf "$c0" "$c1"
      fi
      rm -rf "$out"
      if command -v lmp >/dev/null 2>&1; then
        python3 jobs/peers/lammps_bench.py "$packing" "$steps" "$dt" 100 --procs "$n" 2>/dev/null |
          sed -n "s|^RESULT peer=lammps|SCALING code=lammps case=$case ranks=$n|p"
      fi
    done
  done
done
