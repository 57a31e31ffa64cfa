# A raceway sweep as a Kubernetes Indexed Job: one shard per completion index.
#
#   kubectl apply -f sweeps/cluster/k8s-indexed-job.yaml
#
# Each pod runs `raceway run SWEEP --shard auto --shards N`, which reads
# JOB_COMPLETION_INDEX (set by Kubernetes for completionMode: Indexed) as the
# shard index; N must equal spec.completions. Results go to a shared volume,
# one folder per shard (results/<name>/shard-K-of-N/). Kubernetes sends
# SIGTERM before it stops a pod: raceway commits its finished cases and exits
# 143; the retried pod runs the same command and resumes. Merge afterwards:
#
#   raceway merge /results/<name>/shard-*-of-8 --out /results/<name>/merged
#
# Replace the image (one with the raceway binary), the sweep ConfigMap and
# the volume with your own.
apiVersion: batch/v1
kind: Job
metadata:
  name: raceway-doe-example
spec:
  completions: 8
  parallelism: 8
  completionMode: Indexed
  backoffLimit: 16
  template:
    spec:
      restartPolicy: OnFailure
      terminationGracePeriodSeconds: 120
      containers:
        - name: raceway
          image: registry.example.invalid/raceway:0.1.0
          workingDir: /results
          command: ["raceway", "run", "/sweeps/doe-example.toml",
                    "--shard", "auto", "--shards", "8", "--threads", "4"]
          resources:
            requests: { cpu: "4", memory: 4Gi }
            limits: { cpu: "4", memory: 4Gi }
          volumeMounts:
            - { name: sweeps, mountPath: /sweeps, readOnly: true }
            - { name: results, mountPath: /results }
      volumes:
        - name: sweeps
          configMap: { name: raceway-sweeps }   # kubectl create configmap raceway-sweeps --from-file=sweeps/doe-example.toml
        - name: results
          persistentVolumeClaim: { claimName: raceway-results }
