#!/bin/bash
# Submits a psonn sweep to Slurm: SHARDS array tasks of sweep.sbatch, then merge.sbatch once all
# of them have succeeded. Prints the two job ids.
#   deploy/slurm/submit.sh SHARDS [extra sbatch options, e.g. --partition=gpu --gres=gpu:1]
set -euo pipefail

if [[ $# -lt 1 || ! $1 =~ ^[1-9][0-9]*$ ]]; then
  echo "usage: $0 SHARDS [sbatch options...]" >&2
  exit 2
fi
shards=$1
shift
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)

array=$(sbatch --parsable --array="0-$((shards - 1))" "$@" "$here/sweep.sbatch")
array=${array%%;*}
merge=$(sbatch --parsable --dependency="afterok:$array" --kill-on-invalid-dep=yes "$here/merge.sbatch")
merge=${merge%%;*}
echo "sweep array job $array ($shards shards), merge job $merge"
