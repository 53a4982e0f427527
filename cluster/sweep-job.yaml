# A large sweep as a Kubernetes Indexed Job: pod K of N runs the slice K/N
# of the sample (JOB_COMPLETION_INDEX is K) and writes its rows to a shared
# volume; merge them afterwards with
#   sweep --merge /results/runs-*-of-16.csv --out /results/merged
# The image is one you build with the sweep example and the scenarios/
# directory in its working directory (for example from a Dockerfile that runs
# `cargo build --release --example sweep`); the claim `sweep-results` is a
# ReadWriteMany volume of your cluster.
apiVersion: batch/v1
kind: Job
metadata:
  name: arm-sweep
spec:
  completions: 16
  parallelism: 16
  completionMode: Indexed
  backoffLimit: 4
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: sweep
          image: registry.example/nmpc-sweep:latest
          command:
            - sh
            - -c
            - >-
              sweep scenarios/families/mixed.toml --samples 2000
              --shard "${JOB_COMPLETION_INDEX}/16" --threads 4
              --out /results --quiet
          resources:
            requests:
              cpu: "4"
              memory: 1Gi
          volumeMounts:
            - name: results
              mountPath: /results
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: sweep-results
