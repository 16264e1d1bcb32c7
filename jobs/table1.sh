#!/usr/bin/env bash
# The five scenes of Table 1 (issue 12), one after the other: one line per scene with its wall time,
# why it ended and the figures of its summary.json, and the same as a Markdown table in
# OUT/table1.md (docs/results.md quotes it).
#   bash jobs/table1.sh [OUT_DIR] [GRAINS] [RUNS]
#     OUT_DIR default out/table1-study; GRAINS default 3000: the dry packing of cases/dry-packing.toml
#     (out/dry-packing/packing.txt, made if missing). Another count makes a dry packing of that many
#     grains by the same protocol in a box scaled to it (the 10 mm cube times (GRAINS/3000)^(1/3)).
#     RUNS default "1 2 3 4 5" (a number N is the case runN.toml; any other word the case WORD.toml;
#     "none" makes the bed only).
#     Environment: RANKS (default 1) ranks per scene, BIN (default the release build) the binary,
#     CASE_DIR (default cases/table1) where the case files are (jobs/stress.sh: cases/stress);
#     PLOT (default 1; 0 = none) whether `swell-hpc plot` draws the scenes that ran into OUT/figures,
#     YOUNG (default: the case files' own, 10e3 Pa) the beads' Young's modulus [Pa] in the dry
#     packing and in every scene (the packing is then always made in OUT, in equilibrium at it).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/table1-study}
GRAINS=${2:-3000}
RUNS=${3:-1 2 3 4 5}
RANKS=${RANKS:-1}
CASE_DIR=${CASE_DIR:-cases/table1}
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=1
if [ -z "${BIN:-}" ]; then
  cargo build --release --quiet
  BIN=target/release/swell-hpc
fi
echo "machine: $(getconf _NPROCESSORS_ONLN) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); $(date -u +%F); $GRAINS grains, $RANKS rank(s)"

# The beads' modulus, if asked for, in the dry packing and in every scene.
YOUNG_SED=(-e "")
[ -n "${YOUNG:-}" ] && YOUNG_SED=(-e "s/^young_modulus = [0-9.eE+-]*/young_modulus = $YOUNG/")
if [ "$GRAINS" = 3000 ] && [ -z "${YOUNG:-}" ]; then
  PACK=$(pwd)/out/dry-packing/packing.txt
  [ -f "$PACK" ] || mpirun -n 1 "$BIN" cases/dry-packing.toml > "$OUT/dry-packing.log" 2>&1
else
  side=$(python3 -c "print(f'{0.01 * ($GRAINS / 3000) ** (1 / 3):.6g}')")
  sed -e "s/^count = 3000/count = $GRAINS/" -e "s|^size = .*|size = [$side, $side, $side]|" "${YOUNG_SED[@]}" \
      -e "s|^dir = .*|dir = \"$OUT/dry-packing\"|" cases/dry-packing.toml > "$OUT/dry-packing.toml"
  mpirun -n 1 "$BIN" "$OUT/dry-packing.toml" > "$OUT/dry-packing.log" 2>&1
  PACK=$OUT/dry-packing/packing.txt
fi

[ "$RUNS" = none ] && { echo "bed: $PACK"; exit 0; }
echo "| scene | wall [s] | end | absorption [g/g] | R/R0 | Sw | bed height [mm] | porosity | rebuilds | water balance | truncated (net, of initial) | DEM / geometry / rebuild / flow [s] |" > "$OUT/table1.md"
echo "|---|---|---|---|---|---|---|---|---|---|---|---|" >> "$OUT/table1.md"
# The free top plate keeps its 10 Pa and its mass per section: both scale with the section, which
# goes as (GRAINS / 3000)^(2/3).
AREA=$(python3 -c "print(f'{($GRAINS / 3000) ** (2 / 3):.6g}')")
for r in $RUNS; do
  case $r in [0-9]*) name=run$r ;; *) name=$r ;; esac
  sed -e "s/^count = 3000/count = $GRAINS/" -e "s|path = \".*packing.txt\"|path = \"$PACK\"|" \
      -e "s|^dir = .*|dir = \"$OUT/$name\"|" "${YOUNG_SED[@]}" "$CASE_DIR/$name.toml" \
    | python3 -c "
import re, sys
f = float(sys.argv[1])
t = sys.stdin.read()
t = re.sub(r'mode = \"free\", mass = ([0-9.eE+-]+), load = ([0-9.eE+-]+)',
           lambda m: f'mode = \"free\", mass = {float(m.group(1)) * f:.6g}, load = {float(m.group(2)) * f:.6g}', t)
sys.stdout.write(t)" "$AREA" > "$OUT/$name.toml"
  /usr/bin/time -f "%e" -o "$OUT/$name.wall" mpirun --bind-to none -n "$RANKS" "$BIN" "$OUT/$name.toml" > "$OUT/$name.log" 2>&1 \
    || { echo "$name failed: $(tail -1 "$OUT/$name.log")"; continue; }
  python3 - "$OUT/$name/summary.json" "$name" "$(cat "$OUT/$name.wall")" "$OUT/table1.md" <<'PY'
import json, sys
s = json.load(open(sys.argv[1])); name = sys.argv[2]; wall = float(sys.argv[3])
t = s.get("timers_s", {})
split = "/".join(f"{t.get(k, 0.0):.1f}" for k in ["dem", "geometry", "retriangulation", "flow"])
h0, h1 = 1e3 * s["bed_height_initial_m"], 1e3 * s["bed_height_final_m"]
net = (s.get("truncated_removed_m3", 0.0) - s.get("truncated_added_m3", 0.0)) / s["initial_water_m3"]
end = s.get("end_cause", s.get("end", "?"))
print(f"{name}  wall {wall:7.1f} s  end: {end}  absorption {s['final_absorption_ratio']:.4f} g/g  R/R0 {s.get('final_mean_radius_ratio', 1.0):.4f}"
      f"  Sw {s['final_saturation']:.4f}  bed {h0:.3f} -> {h1:.3f} mm  porosity {s.get('porosity_final', float('nan')):.4f}"
      f"  rebuilds {s.get('retriangulations', 0)}  balance {s.get('water_balance_error', 0.0):.1e}  truncated {100 * net:.2f} %"
      f"  DEM/geometry/rebuild/flow {split} s")
with open(sys.argv[4], "a") as f:
    label = f"#{name[3:]}" if name[:3] == "run" and name[3:].isdigit() else name
    f.write(f"| {label} | {wall:.0f} | {end} | {s['final_absorption_ratio']:.3f} | {s.get('final_mean_radius_ratio', 1.0):.3f} | "
            f"{s['final_saturation']:.3f} | {h0:.2f} -> {h1:.2f} | {s.get('porosity_final', float('nan')):.3f} | {s.get('retriangulations', 0)} | "
            f"{s.get('water_balance_error', 0.0):.1e} | {100 * net:.2f} % | {split} |\n")
PY
done
echo "table: $OUT/table1.md"
# The figures of the scenes that ran (swell-hpc plot: Figs. 5-11, the water balance, section maps;
# docs/postprocessing.md). PLOT=0 leaves them out.
dirs=()
for r in $RUNS; do
  case $r in [0-9]*) name=run$r ;; *) name=$r ;; esac
  [ -f "$OUT/$name/summary.json" ] && dirs+=("$OUT/$name")
done
if ((${#dirs[@]})) && [ "${PLOT:-1}" = 1 ]; then
  "$BIN" plot "${dirs[@]}" --out "$OUT/figures" > "$OUT/plot.log" 2>&1 \
    && { grep alpha_exp "$OUT/plot.log" || true; echo "figures: $OUT/figures"; } \
    || echo "plot failed: $(tail -1 "$OUT/plot.log")"
fi
