#!/bin/bash
# Merges the shards of a psonn sweep into $PSONN_RESULTS/merged once every array task has
# succeeded: submit.sh queues it with --dependency=afterok:<array job>. Same environment as
# sweep.sbatch.
#SBATCH --job-name=psonn-merge
#SBATCH --cpus-per-task=1
#SBATCH --time=00:10:00
#SBATCH --open-mode=append
#SBATCH --output=psonn-merge-%j.log
set -euo pipefail

psonn=${PSONN:-psonn}
results=${PSONN_RESULTS:-results}

"$psonn" merge --out "$results/merged" "$results"/shards/*
