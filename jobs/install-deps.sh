#!/usr/bin/env bash
# Installs the Debian packages swell-hpc builds and tests against. Safe to run any number of times:
# apt-get only installs what is missing. Needs root (or sudo) on Debian 12 or later.
#   jobs/install-deps.sh          build dependencies (MPI, HDF5 parallel, hypre, clang for bindgen) and h5py
#   jobs/install-deps.sh --peers  also the peer codes used by the benchmarks (yade, lammps)
set -euo pipefail
# python3-h5py and python3-matplotlib: the Python example of docs/postprocessing.md (and its test).
pkgs=(libopenmpi-dev openmpi-bin libhdf5-openmpi-dev libhypre-dev libclang-dev pkg-config cmake g++ python3-h5py python3-matplotlib)
if [[ "${1:-}" == "--peers" ]]; then pkgs+=(yade lammps); fi
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]} == 0)); then echo "install-deps: all ${#pkgs[@]} packages present"; exit 0; fi
SUDO=""; [[ $(id -u) -ne 0 ]] && SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
echo "install-deps: installed ${missing[*]}"
