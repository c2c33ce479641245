#!/bin/bash
# Renders one frame of shot.toml in 8 parts, one per task of a Slurm job array:
# part I of 8 is a band of whole tile rows, I counted from 0 as SLURM_ARRAY_TASK_ID
# counts with --array=0-7. Submit it with the merge job after it (README).
#SBATCH --job-name=hairblend-parts
#SBATCH --array=0-7
#SBATCH --cpus-per-task=8
#SBATCH --chdir=/projects/shot
set -euo pipefail
PARTS=8 # the number of tasks of --array
hairblend render shot.toml --part "$SLURM_ARRAY_TASK_ID/$PARTS" -o "parts/shot.$SLURM_ARRAY_TASK_ID.exr" \
    --threads "${SLURM_CPUS_PER_TASK:-1}"
