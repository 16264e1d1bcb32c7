#!/usr/bin/env bash
# Work-precision study (issue 13): Table 1 run #4 (k0 = 10 1/s) on a GRAINS-grain bed of the
# protocol of cases/dry-packing.toml, one control at a time, against a reference run with every
# control at its tightest; then jobs/work_precision.py reads the runs, prints the errors and
# draws error against wall time (log-log, a curve per control) into OUT/work-precision.png.
#   bash jobs/work-precision.sh [OUT_DIR] [GRAINS] [JOBS]
#     OUT_DIR default out/work-precision; GRAINS default 400; JOBS (default 2) runs at a time
#     (wall times then share the machine alike). Environment: BIN the binary (default: release build).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/work-precision}
GRAINS=${2:-400}
JOBS=${3:-2}
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=1
if [ -z "${BIN:-}" ]; then
  cargo build --release --quiet
  BIN=$(pwd)/target/release/swell-hpc
fi
export BIN
# The base case (and its run, a point on every curve) from the Table 1 script.
bash jobs/table1.sh "$OUT/base" "$GRAINS" 4 > "$OUT/base.log"
BASE="$OUT/base/run4.toml"
# name | replacements (from=>to, ';'-separated) of the base case.
variants="
ds-0.2|max_saturation_change = 0.05=>max_saturation_change = 0.2
ds-0.1|max_saturation_change = 0.05=>max_saturation_change = 0.1
ds-0.02|max_saturation_change = 0.05=>max_saturation_change = 0.02
ds-0.01|max_saturation_change = 0.05=>max_saturation_change = 0.01
ds-reference|time_step = \"accuracy\"=>time_step = \"reference\"
tol-1e-4|tolerance = 1e-6=>tolerance = 1e-4
tol-1e-5|tolerance = 1e-6=>tolerance = 1e-5
tol-1e-8|tolerance = 1e-6=>tolerance = 1e-8
tol-1e-10|tolerance = 1e-6=>tolerance = 1e-10
dem-0.3|time_step_safety = 0.2=>time_step_safety = 0.3
dem-0.1|time_step_safety = 0.2=>time_step_safety = 0.1
dem-0.05|time_step_safety = 0.2=>time_step_safety = 0.05
dem-0.025|time_step_safety = 0.2=>time_step_safety = 0.025
reference|max_saturation_change = 0.05=>max_saturation_change = 0.01;tolerance = 1e-6=>tolerance = 1e-10;time_step_safety = 0.2=>time_step_safety = 0.025
"
echo "$variants" | grep -v '^$' | while IFS='|' read -r name edits; do
  python3 - "$BASE" "$OUT/$name.toml" "$edits" "$OUT/$name" <<'PY'
import re, sys
base, out, edits, d = sys.argv[1:]
t = open(base).read()
for e in edits.split(";"):
    a, b = e.split("=>")
    assert a in t, f"{a!r} not in the base case"
    t = t.replace(a, b, 1)
t = re.sub(r'(?m)^dir = .*$', f'dir = "{d}"', t)
open(out, "w").write(t)
PY
  echo "$name"
done | xargs -P "$JOBS" -I{} sh -c 'mpirun --bind-to none -n 1 "$BIN" "'"$OUT"'/{}.toml" > "'"$OUT"'/{}.log" 2>&1 && echo "{} done" || echo "{} FAILED"'
/usr/bin/python3 jobs/work_precision.py "$OUT"
