#!/usr/bin/env bash
# Two-phase drainage of the dry 3000-grain packing, swell-hpc and Yade's TwoPhaseFlowEngine in one
# sitting (issue 10): the quasi-static pc-S curve (our default throat rule, the MS-P rule, Yade) and
# the dynamic drainage (ours on 1 and 2 ranks to residual saturation; Yade's IMPES for a fixed number
# of steps, its cost per step). Prints one line per run and writes the curves side by side.
#   bash jobs/bench-drainage.sh [OUT_DIR] [PARTS]   (needs out/dry-packing/packing.txt;
#     PARTS default "qs yade dyn": dyn = the dynamic drainage on 2 ranks, dyn1 = on 1 rank)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-out/bench-drainage}
PARTS=${2:-qs yade dyn}
PACK=out/dry-packing/packing.txt
[ -f "$PACK" ] || { echo "missing $PACK: run  swell-hpc cases/dry-packing.toml  first" >&2; exit 2; }
mkdir -p "$OUT"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=1
cargo build --release --quiet
BIN=target/release/swell-hpc
echo "machine: $(getconf _NPROCESSORS_ONLN) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); $(date -u +%F)"

run() { # name ranks case_file
  local dir="$OUT/$1"
  /usr/bin/time -f "%e" -o "$dir.wall" mpirun --bind-to core -n "$2" "$BIN" "$3" --out "$dir" > "$dir.log" 2>&1 \
    || { echo "$1 failed: $(tail -1 "$dir.log")"; return 0; }
  python3 - "$dir/summary.json" "$1" "$(cat "$dir.wall")" <<'PY'
import json, sys
s = json.load(open(sys.argv[1])); name = sys.argv[2]; wall = float(sys.argv[3])
line = f"{name:<14} units {s['pore_units']:>5}  wall {wall:7.1f} s  Sw {s['final_saturation']:.4f}"
if "pc_at_sw_half_pa" in s:
    line += f"  pc(Sw=0.5) {s['pc_at_sw_half_pa']:.1f} Pa ({s['pc_at_sw_half_dimensionless']:.2f})  residual {s['residual_saturation']:.4f}"
if "flow_steps" in s:
    dt = s["flow_time_step_s"]
    line += (f"  steps {s['flow_steps']} (+{s['rejected_flow_steps']} redone)  mean step {1e3 * s['mean_flow_step_s']:.2f} ms  simulated {s['flow_simulated_time_s']:.3f} s"
             f"  dt min/mean/max {dt['min']:.1e}/{dt['mean']:.1e}/{dt['max']:.1e} s")
line += f"  balance {s.get('water_balance_error', 0.0):.1e}"
print(line)
PY
}

if [[ " $PARTS " == *" qs "* ]]; then
  sed -e "s|\.\./out/dry-packing|$(pwd)/out/dry-packing|" cases/drainage-quasistatic.toml > "$OUT/qs.toml"
  sed -e 's|entry_factor = 2.0 .*|entry_factor = 1.0\nthroat_radius = "mayer_stowe_princen"|' "$OUT/qs.toml" > "$OUT/qs-msp.toml"
  run qs 1 "$(pwd)/$OUT/qs.toml"
  run qs-2ranks 2 "$(pwd)/$OUT/qs.toml"
  run qs-msp 1 "$(pwd)/$OUT/qs-msp.toml"
fi
if [[ " $PARTS " == *" yade "* ]] && command -v yade > /dev/null; then
  export IPYTHONDIR=/tmp/ipython
  yade -j1 -n -x jobs/peers/yade_drainage_qs.py "$PACK" --out "$OUT/yade-qs.csv" > "$OUT/yade-qs.log" 2>&1 || true
  yade -j1 -n -x jobs/peers/yade_drainage_dyn.py "$PACK" 100 --entry-method 2 --suction 5000 --initial-pc 1000 \
    > "$OUT/yade-dyn.log" 2>&1 || true
  python3 - "$OUT/yade-qs.log" "$OUT/yade-dyn.log" <<'PY'
import json, sys
for path, name in zip(sys.argv[1:], ["yade-qs", "yade-dyn"]):
    lines = [l for l in open(path) if l.startswith("RESULT ")]
    if not lines:
        print(f"{name:<14} failed, see {path}"); continue
    r = json.loads(lines[-1][7:])
    if name == "yade-qs":
        print(f"{name:<14} cells {r['real_cells']}  wall {r['total_s']:.1f} s  pc(Sw=0.5) {r['pc_at_Sw05_Pa']:.1f} Pa "
              f"({r['pc_at_Sw05_R_over_gamma']:.2f})  residual {r['residual_Sw']:.4f}  breakthrough {r['breakthrough_pc_Pa']:.1f} Pa")
    else:
        print(f"{name:<14} units {r['pore_units']}  steps {r['steps_done']}  mean step {1e3 * r['mean_step_s']:.1f} ms  "
              f"simulated {r['sim_time_s']:.2e} s  dt median {r['dt_median_s']:.1e} s  wall per simulated ms {r['wall_s_per_simulated_ms']:.0f} s")
PY
fi
sed -e "s|\.\./out/dry-packing|$(pwd)/out/dry-packing|" cases/drainage-dynamic.toml > "$OUT/dyn.toml"
if [[ " $PARTS " == *" dyn "* ]]; then
  run dyn-2ranks 2 "$(pwd)/$OUT/dyn.toml"
fi
if [[ " $PARTS " == *" dyn1 "* ]]; then
  run dyn-1rank 1 "$(pwd)/$OUT/dyn.toml"
fi
# The quasi-static curves at a few saturations.
python3 - "$OUT" <<'PY'
import csv, os, sys
out = sys.argv[1]
def curve(path, pc, sw):
    if not os.path.exists(path):
        return None
    rows = [r for r in csv.DictReader(l for l in open(path) if not l.startswith("#"))]
    return [(float(r[pc]), float(r[sw])) for r in rows]
curves = {"ours (inscribed, c=2)": curve(f"{out}/qs/drainage-quasistatic-pc-s.csv", "pc_dimensionless", "saturation"),
          "ours (MS-P, c=1)": curve(f"{out}/qs-msp/drainage-quasistatic-pc-s.csv", "pc_dimensionless", "saturation"),
          "Yade (MS-P, c=1)": curve(f"{out}/yade-qs.csv", "pc_R_over_gamma", "Sw")}
curves = {k: v for k, v in curves.items() if v}
print("pc R / gamma at Sw =   " + "  ".join(f"{s:>5.2f}" for s in [0.95, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3]))
for name, c in curves.items():
    vals = []
    for s in [0.95, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3]:
        hit = next((p for p, w in c if w <= s), None)
        vals.append(f"{hit:>5.2f}" if hit is not None else "    -")
    print(f"{name:<22} " + "  ".join(vals))
PY
