#!/bin/bash
# Runs a psonn sweep on Kubernetes: the indexed Job of sweep-job.yaml, then, once every shard
# has succeeded, the merge of merge-job.yaml; one results folder, /results/merged on the
# psonn-results claim. Build and push the image first (Containerfile at the repository's top)
# and set `image:` in both files to it.
#   deploy/k8s/run.sh [kubectl options, e.g. --namespace=lab]
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
timeout=${PSONN_TIMEOUT:-24h}

kubectl "$@" apply -f "$here/sweep-job.yaml"
# Complete, or Failed (an index past its retries): whichever comes first.
kubectl "$@" wait --for=condition=Complete --timeout="$timeout" job/psonn-sweep &
complete=$!
kubectl "$@" wait --for=condition=Failed --timeout="$timeout" job/psonn-sweep &
failed=$!
wait -n "$complete" "$failed" || true
if kubectl "$@" get job/psonn-sweep -o jsonpath='{.status.conditions[?(@.type=="Complete")].status}' | grep -q True; then
  kill "$failed" 2>/dev/null || true
  kubectl "$@" apply -f "$here/merge-job.yaml"
  kubectl "$@" wait --for=condition=Complete --timeout=1h job/psonn-merge
  echo "merged: /results/merged on the psonn-results claim"
else
  kill "$complete" 2>/dev/null || true
  echo "the sweep failed; kubectl $* describe job/psonn-sweep says which shards" >&2
  exit 1
fi
