#!/usr/bin/env bash
# A study as a Slurm job array: each array task runs one shard (every
# SLURM_ARRAY_TASK_COUNT-th trajectory, biggest first) into the shared output
# directory; shards write disjoint files. Resubmitting the same array resumes
# crashed trajectories and skips finished ones.
#
#   sbatch --array=0-63 examples/slurm.sbatch examples/paper.toml
#   jamreplay report paper-runs --out report     # afterwards, on the union
#
#SBATCH --job-name=jamrec-study
#SBATCH --cpus-per-task=1
#SBATCH --mem-per-cpu=2G
#SBATCH --time=24:00:00
#SBATCH --output=jamrec-study-%A_%a.log
set -euo pipefail
study="${1:?usage: sbatch --array=0-N examples/slurm.sbatch STUDY.toml}"
# --shard defaults from SLURM_ARRAY_TASK_ID, _MIN and _COUNT.
exec jamrec study "$study" --jobs "${SLURM_CPUS_PER_TASK:-1}" --quiet
