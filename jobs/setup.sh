#!/usr/bin/env bash
# Installs what swell-hpc needs (Debian packages), builds it, and runs the default case: the
# paper's dry 3000-bead SAP packing (cases/dry-packing.toml), output in out/dry-packing/.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash jobs/install-deps.sh
cargo build --release
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
mpirun -n 1 target/release/swell-hpc cases/dry-packing.toml
