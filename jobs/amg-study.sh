#!/usr/bin/env bash
# The pressure solve at scale (issue 16): BoomerAMG-PCG iterations and times of one saturated
# solve (the permeameter of cases/permeability.toml, tolerance 1e-12) on a packing, for the
# default settings and one change at a time. Prints one line per variant; the study's results
# are in docs/performance.md ("The pressure solve at scale").
#   bash jobs/amg-study.sh PACKING [RANKS] [OUT]      e.g. out/column-packing/packing.txt 2
set -euo pipefail
cd "$(dirname "$0")/.."
PACK=$(realpath "$1"); RANKS=${2:-2}; OUT=${3:-out/amg-study/$(basename "$(dirname "$PACK")")}
mkdir -p "$OUT"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
BIN=${BIN:-target/release/swell-hpc}
declare -a NAMES=(default theta-0.5 theta-0.1 aggressive-1 sweeps-2 falgout pmis pmax-0 pmax-6 classical-interp chebyshev gmres-30 jacobi-l1)
declare -A SOLVER=(
  [default]='{ method = { type = "pcg" }, tolerance = 1e-12 }'
  [theta-0.5]='{ method = { type = "pcg" }, tolerance = 1e-12, amg = { strong_threshold = 0.5 } }'
  [theta-0.1]='{ method = { type = "pcg" }, tolerance = 1e-12, amg = { strong_threshold = 0.1 } }'
  [aggressive-1]='{ method = { type = "pcg" }, tolerance = 1e-12, amg = { aggressive_levels = 1 } }'
  [sweeps-2]='{ method = { type = "pcg" }, tolerance = 1e-12, amg = { sweeps = 2 } }'
  [falgout]='{ method = { type = "pcg" }, tolerance = 1e-12, amg = { coarsening = "falgout", interpolation = "classical", p_max_elements = 0 } }'
  [pmis]='{ method = { type = "pcg" }, tolerance = 1e-12, amg = { coarsening = "pmis" } }'
  [pmax-0]='{ method = { type = "pcg" }, tolerance = 1e-12, amg = { p_max_elements = 0 } }'
  [pmax-6]='{ method = { type = "pcg" }, tolerance = 1e-12, amg = { p_max_elements = 6 } }'
  [classical-interp]='{ method = { type = "pcg" }, tolerance = 1e-12, amg = { interpolation = "classical" } }'
  [chebyshev]='{ method = { type = "pcg" }, tolerance = 1e-12, amg = { relaxation = "chebyshev" } }'
  [gmres-30]='{ method = { type = "gmres", restart = 30 }, tolerance = 1e-12 }'
  [jacobi-l1]='{ method = { type = "pcg" }, tolerance = 1e-12, amg = { relaxation = "l1-jacobi" } }'
)
for v in ${VARIANTS:-${NAMES[@]}}; do
  c="$OUT/$v.toml"
  sed -e "s|^name = \"permeability\"|name = \"amg-$v\"|" -e "s|\.\./out/dry-packing/packing.txt|$PACK|" \
      -e "s|^solver = .*|solver = ${SOLVER[$v]}|" cases/permeability.toml > "$c"
  d="$OUT/$v-$RANKS"
  mpirun --bind-to core -n "$RANKS" "$BIN" "$c" --out "$d" > "$d.log" 2>&1 || { echo "$v: failed: $(tail -1 "$d.log")"; continue; }
  python3 - "$d/summary.json" "$v" "$RANKS" <<'PY'
import json, sys
s = json.load(open(sys.argv[1])); r = s["solver"]
print(f"{sys.argv[2]:>16} ranks {sys.argv[3]}: units {s['flow_units']:>8}  iterations {r['iterations']:>4}  "
      f"setup {r['setup_time_s']:.3f} s  solve {r['solve_time_s']:.3f} s  per iteration {r['solve_time_s'] / max(r['iterations'], 1) * 1e3:.2f} ms  "
      f"K {s['permeability_m2'] if 'permeability_m2' in s else s.get('permeability', {})}  assembly {s['pore_build_time_s']:.2f} s  peak_rss_MB {[round(b / 1e6) for b in s['peak_rss_bytes']]}")
PY
done
