#!/usr/bin/env bash
# Benchmark of the saturated pressure solve (issue 5): setup and solve time and iterations of
# BoomerAMG-PCG on 1 and 2 ranks, and of the direct sparse Cholesky (faer) on 1 rank, for the dry
# 3000-grain packing and jittered-grid packings of 30 000 and 300 000 grains (walls touching the
# grains on all sides; a settled bed with an empty top is not a permeameter).
#   bash jobs/bench-flow.sh [OUT_DIR] [SIZES]   (needs out/dry-packing/packing.txt; SIZES default "3k 30k 300k")
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/bench-flow}
mkdir -p "$OUT"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
cargo build --release --quiet --example bench_pores
BIN=target/release/swell-hpc
[ -f "$OUT/grid-30k.txt" ] || target/release/examples/bench_pores --grid 30000 --write "$OUT/grid-30k.txt"
[ -f "$OUT/grid-300k.txt" ] || target/release/examples/bench_pores --grid 300000 --write "$OUT/grid-300k.txt"
declare -A PACK=([3k]=out/dry-packing/packing.txt [30k]=$OUT/grid-30k.txt [300k]=$OUT/grid-300k.txt)
for size in ${2:-3k 30k 300k}; do
  for method in pcg direct; do
    case_file="$OUT/flow-$size-$method.toml"
    sed -e "s|name = \"permeability\"|name = \"flow-$size-$method\"|" \
        -e "s|\.\./out/dry-packing/packing.txt|$(pwd)/${PACK[$size]}|" \
        -e "s|type = \"pcg\"|type = \"$method\"|" cases/permeability.toml > "$case_file"
    ranks_list="1 2"; [ "$method" = direct ] && ranks_list="1"
    for ranks in $ranks_list; do
      dir="$OUT/$size-$method-$ranks"
      mpirun --bind-to core -n "$ranks" "$BIN" "$case_file" --out "$dir" > "$dir.log" 2>&1 || { echo "$size $method $ranks failed: $(tail -1 "$dir.log")"; continue; }
      python3 - "$dir/summary.json" "$size" "$method" "$ranks" <<'PY'
import json, sys
s = json.load(open(sys.argv[1])); r = s["solver"]
print(f"{sys.argv[2]:>5} {sys.argv[3]:>6} ranks {sys.argv[4]}: units {s['flow_units']:>7}  iterations {r['iterations']:>4}  "
      f"setup {r['setup_time_s']:.4f} s  solve {r['solve_time_s']:.4f} s  residual {r['relative_residual']:.1e}  "
      f"K {s['permeability_m2']:.4e} m2  assembly {s['pore_build_time_s']:.2f} s")
PY
    done
  done
done
