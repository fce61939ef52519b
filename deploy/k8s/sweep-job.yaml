# A psonn sweep as a Kubernetes indexed Job: one pod per shard, the shard's index from the
# controller's JOB_COMPLETION_INDEX, the plan from a ConfigMap, results on a ReadWriteMany
# volume that every node mounts. Run it with deploy/k8s/run.sh, which applies this file, waits
# for every shard and then runs merge-job.yaml, leaving one results folder (/results/merged).
#
# The shard count: Kubernetes tells a pod its index, not the Job's completion count, so the
# count is `completions` (parallelism follows it by a YAML alias) and the pods' PSONN_SHARDS;
# tests/k8s_manifest.rs checks that the two are equal.
#
# A failed pod is not restarted in place (restartPolicy: Never, which backoffLimitPerIndex
# requires): its index gets a new pod, up to backoffLimitPerIndex times, and that pod skips the
# cells the failed one had finished. A shard that exits 2 (bad input: it would fail the same way
# again) fails its index at once (podFailurePolicy).
#
# Kubernetes 1.29 or newer: per-index retries (backoffLimitPerIndex) and the exit-code rule with
# FailIndex are beta and on by default from 1.29.
#
# The plan's 90 cells over 15 shards: 6 cells each (keep the cell count a multiple of the shards).
apiVersion: v1
kind: ConfigMap
metadata:
  name: psonn-sweep
data:
  sweep.toml: |
    particles = [45, 450, 4500]
    hidden = [5, 10, 20]
    seeds = 5
    datasets = ["arbitrary", "circle"]
    iterations = 1000
    layers_template = "2,H,2"
    numerics = "exact"
---
# Fifteen pods on several nodes write into one folder: the claim must be ReadWriteMany (NFS,
# CephFS, a cloud file store); set storageClassName to such a class of your cluster.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: psonn-results
spec:
  accessModes: [ReadWriteMany]
  # storageClassName: nfs-client
  resources:
    requests:
      storage: 10Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: psonn-sweep
spec:
  completions: &shards 15
  parallelism: *shards
  completionMode: Indexed
  backoffLimitPerIndex: 3
  maxFailedIndexes: 15
  podFailurePolicy:
    rules:
      - action: FailIndex
        onExitCodes: { containerName: psonn, operator: In, values: [2] }
  template:
    spec:
      restartPolicy: Never
      # The image's user (Containerfile: UID and GID 10001); fsGroup makes the claim's files
      # writable by it on volumes whose driver applies ownership.
      securityContext: { runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001, fsGroup: 10001 }
      containers:
        - name: psonn
          image: psonn:latest
          command: ["sh", "-c"]
          args:
            - >-
              psonn sweep --config /config/sweep.toml --quiet
              --threads "$PSONN_THREADS"
              --shard "$JOB_COMPLETION_INDEX/$PSONN_SHARDS"
              --out "/results/shards/$JOB_COMPLETION_INDEX"
          env:
            - { name: PSONN_SHARDS, value: "15" }
            # One worker thread per CPU the pod asks for, not per core of the node.
            - name: PSONN_THREADS
              valueFrom:
                resourceFieldRef: { containerName: psonn, resource: requests.cpu, divisor: "1" }
          resources:
            requests: { cpu: "8" }
            # GPU nodes: limits: { nvidia.com/gpu: 1 } and --backend gpu in the command.
          volumeMounts:
            - { name: config, mountPath: /config }
            - { name: results, mountPath: /results }
      volumes:
        - name: config
          configMap: { name: psonn-sweep }
        - name: results
          persistentVolumeClaim: { claimName: psonn-results }
