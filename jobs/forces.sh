#!/usr/bin/env bash
# Scenes of Table 1 with and without the fluid forces on the grains (issue 14; docs/results.md):
# cases/table1/runN.toml and runN-forces.toml, on a dry packing of GRAINS beads made and run with
# the beads' Young's modulus MODULUS (jobs/table1.sh with YOUNG), then side by side against the
# absorption ratio (jobs/forces_compare.py) in OUT/forces.md, and overlaid in OUT/figures
# (`swell-hpc plot`).
#   bash jobs/forces.sh [OUT_DIR] [GRAINS] [MODULUS] [SCENES]
#     OUT_DIR default out/forces-study; GRAINS default 400; MODULUS default 1e6 Pa (the paper's
#     10e3 beads overlap by most of a radius under the suction's forces, beyond the pore geometry's
#     range: docs/method.md §12.6); SCENES default "4 3".
#     Environment as jobs/table1.sh (RANKS, BIN, PLOT); END_TIME [s], if set, ends every scene
#     there (scene #2 takes hours: docs/results.md); INTERFACE, if set, is the forces' law of the
#     units with an interface (forces.interface: full, wetted, water; docs/case-reference.md).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/forces-study}
GRAINS=${2:-400}
MODULUS=${3:-1e6}
SCENES=${4:-4 3}
mkdir -p "$OUT/cases"
OUT=$(cd "$OUT" && pwd)
END_SED=(-e "")
[ -n "${END_TIME:-}" ] && END_SED=(-e "s/^end_time = .*/end_time = $END_TIME/")
runs=()
for n in $SCENES; do
  for name in "run$n" "run$n-forces"; do
    sed "${END_SED[@]}" "cases/table1/$name.toml" > "$OUT/cases/$name.toml"
    if [ -n "${INTERFACE:-}" ] && [ "$name" != "run$n" ]; then
      sed -i "s/^interface = \"[a-z]*\"/interface = \"$INTERFACE\"/" "$OUT/cases/$name.toml"
    fi
    runs+=("$name")
  done
done
PLOT=0 YOUNG=$MODULUS CASE_DIR="$OUT/cases" bash jobs/table1.sh "$OUT" "$GRAINS" "${runs[*]}"
{
  echo "Beads of E = $MODULUS Pa, $GRAINS grains: bash jobs/forces.sh $*${END_TIME:+ (END_TIME=$END_TIME s)}${INTERFACE:+ (INTERFACE=$INTERFACE)}"
  echo
  /usr/bin/python3 jobs/forces_compare.py "$OUT" $SCENES
} > "$OUT/forces.md"
echo "comparison: $OUT/forces.md"
if [ "${PLOT:-1}" = 1 ]; then
  BIN=${BIN:-target/release/swell-hpc}
  dirs=()
  for name in "${runs[@]}"; do [ -f "$OUT/$name/summary.json" ] && dirs+=("$OUT/$name"); done
  "$BIN" plot "${dirs[@]}" --out "$OUT/figures" > "$OUT/plot.log" 2>&1 \
    && echo "figures: $OUT/figures" || echo "plot failed: $(tail -1 "$OUT/plot.log")"
fi
