#!/bin/bash
# Weak scaling of the coupled step (issue 16): a bed of COPIES_PER_RANK segments of a packing per
# rank, stacked along z (jobs/stack_packing.py), 1 .. SLURM_NTASKS ranks (doubling), a fixed
# window of the swelling; each stage timed (DEM, geometry update, re-triangulation, flow).
#   SEGMENT=out/column-packing/packing.txt CASE=cases/column-0.2m.toml END=0.002 sbatch jobs/slurm/coupled-weak.sbatch
# Output: out/coupled-weak/N/summary.json and out/coupled-weak.csv.
#SBATCH --job-name=swell-coupled-weak
#SBATCH --nodes=16
#SBATCH --ntasks-per-node=64
#SBATCH --cpus-per-task=1
#SBATCH --time=04:00:00
#SBATCH --output=swell-coupled-weak-%j.log
set -euo pipefail
cd "${SLURM_SUBMIT_DIR:-.}"
# Site modules: edit this line for your cluster.
module purge 2>/dev/null || true
module load gcc openmpi hdf5/parallel hypre 2>/dev/null || echo "coupled-weak: module names differ here; set up MPI, parallel HDF5 and hypre by hand"
export OMP_NUM_THREADS=1
SEGMENT=${SEGMENT:-out/column-packing/packing.txt}
CASE=${CASE:-cases/column-0.2m.toml}
END=${END:-0.002}
PER=${COPIES_PER_RANK:-1}
MAX=${SLURM_NTASKS:-2}
cargo build --release
BIN=target/release/swell-hpc
LAUNCH=${LAUNCH:-srun --cpu-bind=cores}
mkdir -p out/coupled-weak
for ((n = 1; n <= MAX; n *= 2)); do
  dir=out/coupled-weak/$n
  mkdir -p "$dir"
  python3 jobs/stack_packing.py "$SEGMENT" $((n * PER)) "$dir/packing.txt"
  count=$(grep -vc '^#' "$dir/packing.txt")
  sed -e "s/^end_time = .*/end_time = $END/" -e "s/^count = .*/count = $count/" \
      -e "s|^initial = .*|initial = { kind = \"file\", path = \"packing.txt\" }|" "$CASE" > "$dir/case.toml"
  $LAUNCH -n "$n" "$BIN" "$dir/case.toml" --out "$dir"
done
python3 jobs/coupled_scaling.py weak out/coupled-weak > out/coupled-weak.csv
cat out/coupled-weak.csv
