#!/bin/bash
# Runs a psonn sweep on Kubernetes: the indexed Job of sweep-job.yaml, then, once every shard
# has succeeded, the merge of merge-job.yaml; one results folder, /results/merged on the
# psonn-results claim. Build and push the image first (Containerfile at the repository's top)
# and set `image:` in both files to it. Kubernetes 1.29 or newer; any bash from 3.2 on.
#   deploy/k8s/run.sh [kubectl options, e.g. --namespace=lab]
#
# A second run starts both Jobs afresh (a finished Job's conditions would otherwise answer at
# once, from the last run): the shards skip the cells already on the claim, so only what is
# missing runs, and the merge is made again.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
timeout=${PSONN_TIMEOUT:-86400}   # seconds
poll=${PSONN_POLL:-10}            # seconds between looks at the Job

kubectl ${1+"$@"} delete job/psonn-merge job/psonn-sweep --ignore-not-found --wait=true
kubectl ${1+"$@"} apply -f "$here/sweep-job.yaml"

# condition TYPE [kubectl options]: the sweep Job's condition of that type, "True" once it holds.
condition() {
  local type=$1
  shift
  kubectl ${1+"$@"} get job/psonn-sweep -o jsonpath="{.status.conditions[?(@.type==\"$type\")].status}"
}
waited=0
while true; do
  if [[ $(condition Complete ${1+"$@"}) == True ]]; then break; fi
  if [[ $(condition Failed ${1+"$@"}) == True ]]; then
    echo "the sweep failed; kubectl $* describe job/psonn-sweep says which shards" >&2
    exit 1
  fi
  if ((waited >= timeout)); then
    echo "the sweep did not end within $timeout s (PSONN_TIMEOUT); it goes on running" >&2
    exit 1
  fi
  sleep "$poll"
  waited=$((waited + poll))
done
kubectl ${1+"$@"} apply -f "$here/merge-job.yaml"
kubectl ${1+"$@"} wait --for=condition=Complete --timeout=1h job/psonn-merge
echo "merged: /results/merged on the psonn-results claim"
