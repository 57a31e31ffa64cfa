#!/usr/bin/env bash
# A raceway sweep as a Slurm job array: one shard per array task.
#
#   sbatch --array=0-39 sweeps/cluster/slurm-array.sbatch sweeps/doe-example.toml
#
# Each task runs `raceway run SWEEP --shard auto`, which reads
# SLURM_ARRAY_TASK_ID/MIN/STEP/COUNT (shard = (ID - MIN) / STEP, of COUNT)
# and writes results/<name>/shard-K-of-N/. A task that hits its time limit is
# sent SIGTERM: raceway commits its finished cases and exits 143;
# resubmitting the same array (or `scontrol requeue`) resumes each shard
# where it stopped. When every task is done, merge the shards:
#
#   raceway merge results/<name>/shard-*-of-40 --out results/<name>/merged
#
# Adjust the resources below to your site; --cpus-per-task is the number of
# worker threads each shard uses.
#SBATCH --job-name=raceway
#SBATCH --cpus-per-task=4
#SBATCH --mem-per-cpu=1G
#SBATCH --time=04:00:00
#SBATCH --output=raceway-%A_%a.log
#SBATCH --signal=TERM@120
set -euo pipefail

SWEEP="${1:?usage: sbatch --array=0-N sweeps/cluster/slurm-array.sbatch SWEEP.toml}"
RACEWAY="${RACEWAY:-raceway}"

# Same command for a first run and a resubmission: a partial shard resumes.
exec "$RACEWAY" run "$SWEEP" --shard auto --threads "${SLURM_CPUS_PER_TASK:-1}"
