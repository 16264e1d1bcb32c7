#!/usr/bin/env bash
# Runs every test: unit tests, the validation tests against analytic solutions, the dry-packing
# regression and real mpirun runs of the binary. Installs the Debian packages first if missing.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash jobs/install-deps.sh
# Open MPI refuses to start as root unless told; CI runs as root.
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
# Tests run optimised: the validation cases take tens of thousands of DEM steps.
cargo test --release --workspace --all-targets
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --quiet
