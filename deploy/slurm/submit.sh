#!/bin/bash
# Submits a psonn sweep to Slurm: SHARDS array tasks of sweep.sbatch, then merge.sbatch once all
# of them have succeeded. Every sbatch option given reaches both jobs (a site's --partition,
# --account, --qos). Prints the two job ids.
#   deploy/slurm/submit.sh SHARDS [sbatch options, e.g. --partition=gpu --account=lab --gres=gpu:1]
#
# CPUs per task: --cpus-per-task=N among the options, else $PSONN_CPUS, else the fewest CPUs of
# a node of the partition (sinfo), so every task fits on every node. A request larger than every
# node of the partition is refused here: Slurm would leave the array pending forever.
set -euo pipefail

if [[ $# -lt 1 || ! $1 =~ ^[1-9][0-9]*$ ]]; then
  echo "usage: $0 SHARDS [sbatch options...]" >&2
  exit 2
fi
shards=$1
shift
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)

cpus=${PSONN_CPUS:-}
partition=
args=("$@")
for ((i = 0; i < ${#args[@]}; i++)); do
  case ${args[i]} in
    --cpus-per-task=*) cpus=${args[i]#*=} ;;
    -c | --cpus-per-task) cpus=${args[i + 1]:-} ;;
    -c*) cpus=${args[i]#-c} ;;
    --partition=*) partition=${args[i]#*=} ;;
    -p | --partition) partition=${args[i + 1]:-} ;;
    -p*) partition=${args[i]#-p} ;;
  esac
done
if [[ -n $cpus && ! $cpus =~ ^[1-9][0-9]*$ ]]; then
  echo "$0: --cpus-per-task: expected a positive whole number, got '$cpus'" >&2
  exit 2
fi

# The CPUs of each node of the partition (every partition when none is named).
where=
[[ -n $partition ]] && where=" in partition '$partition'"
if node_cpus=$(sinfo -h -N ${partition:+--partition="$partition"} -o %c 2>/dev/null) && [[ -n $node_cpus ]]; then
  fewest=$(sort -n <<<"$node_cpus" | head -n 1)
  most=$(sort -n <<<"$node_cpus" | tail -n 1)
  if [[ -z $cpus ]]; then
    cpus=$fewest
    echo "$0: $cpus CPUs per task (the fewest of a node$where; set --cpus-per-task or PSONN_CPUS to change)" >&2
  elif ((cpus > most)); then
    echo "$0: --cpus-per-task=$cpus, but no node$where has more than $most CPUs (sinfo): the array would never start" >&2
    exit 2
  fi
else
  echo "$0: sinfo gave no node list$where; CPUs per task not checked" >&2
  cpus=${cpus:-1}
fi

array=$(sbatch --parsable --array="0-$((shards - 1))" --export="ALL,PSONN_SHARDS=$shards" "$@" \
  --cpus-per-task="$cpus" "$here/sweep.sbatch")
array=${array%%;*}
merge=$(sbatch --parsable --dependency="afterok:$array" --kill-on-invalid-dep=yes "$@" \
  --cpus-per-task=1 "$here/merge.sbatch")
merge=${merge%%;*}
echo "sweep array job $array ($shards shards), merge job $merge"
