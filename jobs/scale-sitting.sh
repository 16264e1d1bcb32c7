#!/usr/bin/env bash
# One sitting of the scale measurements of issue 16 on this machine (docs/performance.md, "Scale"):
# the pore-unit assembly and the saturated solve (permeameter, jobs/amg-study.sh default settings)
# on the 3000-grain packing, the settled 30 000-grain bed and the 0.2 m column on 1 and 2 ranks,
# with the peak memory of every rank; then the DEM strong scaling 1 -> 2 ranks against LAMMPS
# (jobs/scaling-local.sh); then the 2-million-grain beaker on 2 ranks (cases/beaker-2M.toml, its
# generated bed made by jobs/beaker_packing.py if it is not there).
#   bash jobs/scale-sitting.sh [REPEATS]      (default 2; needs the packings of cases/dry-packing.toml,
#                                              cases/bed-30k.toml and cases/column/packing.toml)
set -euo pipefail
cd "$(dirname "$0")/.."
repeats=${1:-2}
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
echo "# $(date -u +%FT%TZ) $(lscpu | sed -n 's/^Model name: *//p') ($(nproc) cores), commit $(git rev-parse --short HEAD)"
for pk in dry-packing bed-30k column-packing; do
  for n in 1 2; do
    VARIANTS=default bash jobs/amg-study.sh "out/$pk/packing.txt" "$n" "out/scale-sitting/$pk" | sed "s/^/PERMEAMETER $pk /"
    python3 - "out/scale-sitting/$pk/default-$n/summary.json" "$pk" "$n" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
print(f"ASSEMBLY {sys.argv[2]} ranks {sys.argv[3]}: cells {s['cells']} units {s['pore_units']} build {s['pore_build_time_s']:.3f} s "
      f"(triangulation {s['triangulation_time_s']:.3f}, cell geometry {s['cell_geometry_time_s']:.3f}, merge {s['merge_time_s']:.3f} in {s['merge_rounds']} rounds)")
PY
  done
done
bash jobs/scaling-local.sh "$repeats"
[[ -r out/beaker-packing/packing.txt ]] || python3 jobs/beaker_packing.py out/beaker-packing/packing.txt
mpirun --bind-to core -n 2 target/release/swell-hpc cases/beaker-2M.toml > out/beaker-2M.log 2>&1 || { tail -5 out/beaker-2M.log; exit 1; }
python3 - out/beaker-2M/summary.json <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
t = s["timers_s"]
print(f"BEAKER grains {s['grains']} cells {s['cells']} units {s['pore_units']} DEM {s['steps']} steps {t.get('dem', 0):.1f} s "
      f"({s['grain_steps_per_second']:.3e} grain-steps/s), assembly {s['pore_build_time_s']:.1f} s (triangulation {s['triangulation_time_s']:.1f}, "
      f"geometry {s['cell_geometry_time_s']:.1f}, merge {s['merge_time_s']:.1f}), saturated solve {t.get('saturated_flow', 0):.1f} s "
      f"({s['solver']['iterations']} iterations, setup {s['solver']['setup_time_s']:.2f} s, solve {s['solver']['solve_time_s']:.2f} s), "
      f"wall {s['wall_time_s']:.1f} s, peak RSS per rank {[round(b / 1e9, 2) for b in s['peak_rss_bytes']]} GB")
PY
