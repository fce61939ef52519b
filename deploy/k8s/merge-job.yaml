# The merge of a finished psonn sweep (sweep-job.yaml): one pod that combines the shards'
# folders into /results/merged on the same claim. deploy/k8s/run.sh applies it once every shard
# has succeeded.
apiVersion: batch/v1
kind: Job
metadata:
  name: psonn-merge
spec:
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      securityContext: { runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001, fsGroup: 10001 }
      containers:
        - name: psonn
          image: psonn:latest
          command: ["sh", "-c"]
          args:
            - psonn merge --quiet --out /results/merged /results/shards/*
          resources:
            requests: { cpu: "1" }
          volumeMounts:
            - { name: results, mountPath: /results }
      volumes:
        - name: results
          persistentVolumeClaim: { claimName: psonn-results }
