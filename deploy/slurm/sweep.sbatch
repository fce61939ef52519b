#!/bin/bash
# One shard of a psonn sweep per array task. Submit with submit.sh (which sets the array size,
# the CPUs per task and the shard count, and queues the merge after it), or by hand with the
# shard count in PSONN_SHARDS:
#   PSONN_SHARDS=15 sbatch --array=0-14 --cpus-per-task=8 deploy/slurm/sweep.sbatch
#   PSONN_SHARDS=15 sbatch --array=3 --cpus-per-task=8 deploy/slurm/sweep.sbatch   # shard 3 again
#
# A task that is preempted, or requeued by hand (`scontrol requeue JOBID_TASK`), runs again in the
# same folder and skips the cells it had finished; its log is appended to, not overwritten. A task
# that is cancelled (`scancel`) or fails does not run again, and the merge queued after the array
# (afterok) is cancelled with it: resubmit that shard with the same count, then the merge, e.g.
#   shard=$(PSONN_SHARDS=15 sbatch --parsable --array=3 --cpus-per-task=8 deploy/slurm/sweep.sbatch)
#   sbatch --dependency="afterok:${shard%%;*}" deploy/slurm/merge.sbatch
# A shard folder records its I/N: a re-run with another count or index is refused (exit 2).
#
# GPU nodes: submit with --gres=gpu:1 and PSONN_BACKEND=gpu; the cells of one network then run as
# one batch on the task's GPU.
#
# Environment (export before sbatch; sbatch passes the environment on):
#   PSONN_SHARDS   the sweep's shard count     (required: submit.sh sets it)
#   PSONN          the psonn binary            (default: psonn on PATH)
#   PSONN_CONFIG   the sweep's TOML plan       (default: sweep.toml)
#   PSONN_RESULTS  the results folder, on storage every node sees (default: results)
#   PSONN_BACKEND  auto, cpu or gpu            (default: auto)
#SBATCH --job-name=psonn-sweep
#SBATCH --time=02:00:00
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=psonn-sweep-%A_%a.log
set -euo pipefail

if [[ ! ${PSONN_SHARDS:-} =~ ^[1-9][0-9]*$ ]]; then
  echo "PSONN_SHARDS must be the sweep's shard count (e.g. PSONN_SHARDS=15 sbatch --array=0-14 ...), got '${PSONN_SHARDS:-}'" >&2
  exit 2
fi
psonn=${PSONN:-psonn}
config=${PSONN_CONFIG:-sweep.toml}
results=${PSONN_RESULTS:-results}
backend=${PSONN_BACKEND:-auto}
shard="$SLURM_ARRAY_TASK_ID/$PSONN_SHARDS"

echo "psonn shard $shard, attempt $((${SLURM_RESTART_COUNT:-0} + 1)), on $(hostname), $(date -u +%FT%TZ)"
"$psonn" sweep --config "$config" --backend "$backend" --threads "${SLURM_CPUS_PER_TASK:-1}" \
  --shard "$shard" --out "$results/shards/$SLURM_ARRAY_TASK_ID"
