#!/bin/bash
# Renders frames 1-240 of shot.toml as a Slurm job array: 24 tasks of 10 frames.
# Submit with `sbatch slurm_frames.sh`, hairblend on the PATH of the nodes.
# --chdir is the shot's folder (edit it, or override: sbatch --chdir=DIR ...):
# every path below is relative to it, whichever folder sbatch runs in.
#SBATCH --job-name=hairblend-shot
#SBATCH --array=0-23
#SBATCH --cpus-per-task=8
#SBATCH --chdir=/projects/shot
set -euo pipefail
FRAMES_PER_TASK=10
START=$(( SLURM_ARRAY_TASK_ID * FRAMES_PER_TASK + 1 ))
END=$(( START + FRAMES_PER_TASK - 1 ))
# hairblend makes out/ and logs/ itself; ${...:-1}: one thread if Slurm gave no count.
hairblend render shot.toml --frames "$START-$END" -o 'out/shot.{frame:04}.exr' \
    --resume --keep-going --quiet --log "logs/shot.$SLURM_ARRAY_TASK_ID.jsonl" \
    --threads "${SLURM_CPUS_PER_TASK:-1}"
