# A psonn sweep as a Kubernetes indexed Job: one pod per shard, the shard's index from the
# controller's JOB_COMPLETION_INDEX, the plan from a ConfigMap, results on a shared volume.
# Keep `completions` and the shard count in the command equal. A restarted pod re-runs its
# shard and skips the cells it had finished. Merge afterwards (one pod or any machine that
# mounts the volume): psonn merge --out /results/merged /results/shards/*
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
apiVersion: batch/v1
kind: Job
metadata:
  name: psonn-sweep
spec:
  completions: 16
  parallelism: 16
  completionMode: Indexed
  backoffLimitPerIndex: 3
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: psonn
          image: your-registry/psonn:latest
          command: ["sh", "-c"]
          args:
            - >-
              psonn sweep --config /config/sweep.toml --quiet
              --shard "$JOB_COMPLETION_INDEX/16"
              --out "/results/shards/$JOB_COMPLETION_INDEX"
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
