#!/bin/bash
# Strong scaling of the coupled step (issue 16): one bed, 1 .. SLURM_NTASKS ranks (doubling), a
# fixed window of the swelling; each stage timed (DEM, geometry update, re-triangulation, flow).
#   CASE=cases/column-0.2m.toml END=0.002 sbatch jobs/slurm/coupled-strong.sbatch
# Needs the bed's packing first: srun -n 8 target/release/swell-hpc cases/column/packing.toml
# The slabs must stay thicker than the triangulation halo (pores.halo_diameters x the largest grain
# diameter, 1.84 mm here): the 0.2 m column takes at most about 100 ranks (docs/performance.md).
# Output: out/coupled-strong/N/summary.json and out/coupled-strong.csv.
#SBATCH --job-name=swell-coupled-strong
#SBATCH --nodes=1
#SBATCH --ntasks-per-node=64
#SBATCH --cpus-per-task=1
#SBATCH --time=04:00:00
#SBATCH --output=swell-coupled-strong-%j.log
set -euo pipefail
cd "${SLURM_SUBMIT_DIR:-.}"
# Site modules: edit this line for your cluster.
module purge 2>/dev/null || true
module load gcc openmpi hdf5/parallel hypre 2>/dev/null || echo "coupled-strong: module names differ here; set up MPI, parallel HDF5 and hypre by hand"
export OMP_NUM_THREADS=1
CASE=${CASE:-cases/column-0.2m.toml}
END=${END:-0.002}
MAX=${SLURM_NTASKS:-2}
cargo build --release
BIN=target/release/swell-hpc
LAUNCH=${LAUNCH:-srun --cpu-bind=cores}     # or: mpirun --bind-to core
mkdir -p out/coupled-strong
for ((n = 1; n <= MAX; n *= 2)); do
  dir=out/coupled-strong/$n
  mkdir -p "$dir"
  sed -e "s/^end_time = .*/end_time = $END/" "$CASE" > "$dir/case.toml"
  # The packing path of the case is relative to its own directory.
  sed -i "s|path = \"\.\./|path = \"$(cd "$(dirname "$CASE")/.." && pwd)/|" "$dir/case.toml"
  $LAUNCH -n "$n" "$BIN" "$dir/case.toml" --out "$dir"
done
python3 jobs/coupled_scaling.py strong out/coupled-strong > out/coupled-strong.csv
cat out/coupled-strong.csv
