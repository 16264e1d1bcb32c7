#!/usr/bin/env bash
# Installs what swell-hpc needs (Debian packages), builds it, runs the default case (the paper's dry
# 3000-bead SAP packing, cases/dry-packing.toml, output in out/dry-packing/), and then shows the
# paper: Table 1 run #3 (k0 = 1 1/s, the bed swelling from its own pore water while air enters from
# the top) on a 400-grain bed of the same protocol, on 2 ranks, and its figures (Figs. 5-11 and the
# section maps of the air front) in out/quickstart/figures/. After the build, 3 min 42 s on 2 cores
# (measured 2026-12-15: the 400-grain packing, run #3 in 220 s on 2 ranks, the plot).
#   SETUP_GRAINS (default 400) the bed of the run #3 demo; 3000 is the paper's bed (about an hour).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash jobs/install-deps.sh
cargo build --release
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
BIN=$(pwd)/target/release/swell-hpc
mpirun -n 1 "$BIN" cases/dry-packing.toml
GRAINS=${SETUP_GRAINS:-400}
echo "setup: Table 1 run #3 on a $GRAINS-grain bed, 2 ranks (jobs/table1.sh; log in out/quickstart/run3.log)"
BIN=$BIN RANKS=2 bash jobs/table1.sh out/quickstart "$GRAINS" 3
echo "setup: the figures of run #3 are in out/quickstart/figures/ (fig05..fig11, section maps; docs/postprocessing.md says what each is)"
