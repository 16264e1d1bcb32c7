#!/bin/bash
# Strong scaling of the swell-hpc DEM: one fixed bed, 1 .. SLURM_NTASKS ranks (doubling).
#   sbatch jobs/slurm/strong-scaling.sbatch                 # defaults below
#   CASE=cases/bench-dem-30k.toml STEPS=2000 sbatch jobs/slurm/strong-scaling.sbatch
# Needs the bed's packing first (e.g. `srun -n 8 target/release/swell-hpc cases/bed-30k.toml`).
# Output: out/strong/N/summary.json per rank count and out/strong/scaling.csv.
#SBATCH --job-name=swell-strong
#SBATCH --nodes=1
#SBATCH --ntasks-per-node=64
#SBATCH --cpus-per-task=1
#SBATCH --time=01:00:00
#SBATCH --output=swell-strong-%j.log
set -euo pipefail
cd "${SLURM_SUBMIT_DIR:-.}"

# Site modules: adapt the names to your cluster (these are typical).
module purge 2>/dev/null || true
module load gcc openmpi hdf5/parallel hypre 2>/dev/null || echo "strong-scaling: module names differ here; set up MPI + parallel HDF5 by hand"
export HDF5_DIR=${HDF5_DIR:-}            # point at a parallel HDF5 if pkg-config does not find it
export OMP_NUM_THREADS=1

CASE=${CASE:-cases/bench-dem-30k.toml}
STEPS=${STEPS:-2000}
MAX=${SLURM_NTASKS:-2}
cargo build --release
BIN=target/release/swell-hpc
LAUNCH=${LAUNCH:-srun --cpu-bind=cores}     # or: mpirun --bind-to core

mkdir -p out/strong
echo "ranks,grains,steps,wall_s,grain_steps_per_s,halo_s_per_step,efficiency" > out/strong-scaling.csv.tmp
t1=""
for ((n = 1; n <= MAX; n *= 2)); do
  dir=out/strong/$n
  $LAUNCH -n "$n" "$BIN" bench "$CASE" --steps "$STEPS" --out "$dir"
  read -r grains wall rate halo < <(python3 -c "import json;s=json.load(open('$dir/summary.json'));print(s['grains'],s['wall_time_s'],s['grain_steps_per_second'],s['halo_time_per_step_s'])")
  [[ -z $t1 ]] && t1=$wall
  eff=$(python3 -c "print($t1/($n*$wall))")
  echo "$n,$grains,$STEPS,$wall,$rate,$halo,$eff" >> out/strong-scaling.csv.tmp
done
mv out/strong-scaling.csv.tmp out/strong-scaling.csv
cat out/strong-scaling.csv
