#!/usr/bin/env bash
# Work-precision study (issue 13): one scene on a GRAINS-grain bed of the protocol of
# cases/dry-packing.toml, one control at a time, against a reference run with every control at
# the tightest value of the study; then jobs/work_precision.py prints the errors and the orders
# and draws error against wall time (log-log, a curve per control) into OUT/work-precision.png.
#   bash jobs/work-precision.sh [OUT_DIR] [GRAINS] [JOBS] [SCENE]
#     OUT_DIR default out/work-precision; GRAINS default 200; JOBS (default 2) runs at a time
#     (wall times then share the machine alike); SCENE a Table 1 run number (default 3) or
#     "drainage" (cases/drainage-dynamic.toml on the same bed). The controls and their values are
#     in jobs/work_precision.py. Environment: BIN the binary (default: the release build).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/work-precision}
GRAINS=${2:-200}
JOBS=${3:-2}
SCENE=${4:-3}
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=1
if [ -z "${BIN:-}" ]; then
  cargo build --release --quiet
  BIN=$(pwd)/target/release/swell-hpc
fi
export BIN
echo "machine: $(getconf _NPROCESSORS_ONLN) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); $(date -u +%F); $GRAINS grains; scene $SCENE; $JOBS runs at a time"
# The base case from the Table 1 script (which makes the bed); its run is a point on every curve.
if [ "$SCENE" = drainage ]; then
  bash jobs/table1.sh "$OUT/bed" "$GRAINS" none > "$OUT/bed.log"
  kind=drainage
  sed -e "s|path = \".*packing.txt\"|path = \"$OUT/bed/dry-packing/packing.txt\"|" -e "s|^dir = .*|dir = \"$OUT/base\"|" \
    cases/drainage-dynamic.toml > "$OUT/base.toml"
  mpirun --bind-to none -n 1 "$BIN" "$OUT/base.toml" > "$OUT/base.log" 2>&1
else
  kind=coupled
  bash jobs/table1.sh "$OUT/bed" "$GRAINS" "$SCENE" > "$OUT/bed.log"
  sed -e "s|^dir = .*|dir = \"$OUT/base\"|" "$OUT/bed/run$SCENE.toml" > "$OUT/base.toml"
  rm -rf "$OUT/base"; mv "$OUT/bed/run$SCENE" "$OUT/base"
fi
/usr/bin/python3 jobs/work_precision.py make "$kind" "$OUT/base.toml" "$OUT" \
  | xargs -P "$JOBS" -I{} sh -c 'mpirun --bind-to none -n 1 "$BIN" "'"$OUT"'/{}.toml" > "'"$OUT"'/{}.log" 2>&1 && echo "{} done" || echo "{} FAILED: $(tail -1 "'"$OUT"'/{}.log")"'
/usr/bin/python3 jobs/work_precision.py report "$kind" "$OUT" | tee "$OUT/report.md"
