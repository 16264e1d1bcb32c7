#!/bin/bash
# Weak scaling of the swell-hpc DEM: GRAINS_PER_RANK beads per rank in a column whose height grows
# with the rank count (so each slab keeps the same size), 1 .. SLURM_NTASKS ranks (doubling).
# The scene is a settling bed (random placement under gravity, local damping), which costs about
# what a packed bed costs per grain-step and needs no prior compaction.
#   GRAINS_PER_RANK=30000 STEPS=2000 sbatch jobs/slurm/weak-scaling.sbatch
# Output: out/weak/N/summary.json and out/weak-scaling.csv.
#SBATCH --job-name=swell-weak
#SBATCH --nodes=1
#SBATCH --ntasks-per-node=64
#SBATCH --cpus-per-task=1
#SBATCH --time=01:00:00
#SBATCH --output=swell-weak-%j.log
set -euo pipefail
cd "${SLURM_SUBMIT_DIR:-.}"
module purge 2>/dev/null || true
module load gcc openmpi hdf5/parallel hypre 2>/dev/null || echo "weak-scaling: module names differ here; set up MPI + parallel HDF5 by hand"
export OMP_NUM_THREADS=1

PER=${GRAINS_PER_RANK:-30000}
STEPS=${STEPS:-2000}
MAX=${SLURM_NTASKS:-2}
cargo build --release
BIN=target/release/swell-hpc
LAUNCH=${LAUNCH:-srun --cpu-bind=cores}
mkdir -p out/weak
echo "ranks,grains,steps,wall_s,grain_steps_per_s_per_rank,halo_s_per_step,efficiency" > out/weak-scaling.csv.tmp
r1=""
for ((n = 1; n <= MAX; n *= 2)); do
  dir=out/weak/$n
  mkdir -p "$dir"
  # Column 10 mm x 10 mm; height for a solid fraction of 0.25 at 460 um: PER * 5.1e-11 / (0.25 * 1e-4) m per rank.
  height=$(python3 -c "print($n * $PER * 5.0965e-11 / (0.25 * 1e-4))")
  sed -e "s/@COUNT@/$((n * PER))/" -e "s/@HEIGHT@/$height/" jobs/slurm/weak-template.toml.in > "$dir/case.toml"
  $LAUNCH -n "$n" "$BIN" "$dir/case.toml" --out "$dir"
  read -r grains wall rate halo < <(python3 -c "import json;s=json.load(open('$dir/summary.json'));print(s['grains'],s['wall_time_s'],s['grain_steps_per_second'],s['halo_time_per_step_s'])")
  per_rank=$(python3 -c "print($rate/$n)")
  [[ -z $r1 ]] && r1=$per_rank
  eff=$(python3 -c "print($per_rank/$r1)")
  echo "$n,$grains,$STEPS,$wall,$per_rank,$halo,$eff" >> out/weak-scaling.csv.tmp
done
mv out/weak-scaling.csv.tmp out/weak-scaling.csv
cat out/weak-scaling.csv
