# A sweep as a Kubernetes Indexed Job: pod K of N (JOB_COMPLETION_INDEX is
# K) runs the slice K/N of a family's sample (the samples i with
# i % N == K) and writes its rows to a shared volume as
# /results/runs-K-of-N.csv; cluster/sweep-merge-job.yaml merges them:
#
#   kubectl apply -f cluster/sweep-job.yaml
#   kubectl wait --for=condition=complete --timeout=24h job/arm-sweep
#   kubectl apply -f cluster/sweep-merge-job.yaml
#
# The image is cluster/Dockerfile's (the sweep binary on the PATH, the
# repository's scenarios/ in its working directory); push it where the
# cluster pulls from and name it below. The claim `sweep-results` is a
# ReadWriteMany volume of your cluster. SHARDS must equal `completions`.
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
          env:
            - name: FAMILY
              value: scenarios/families/mixed.toml
            - name: SAMPLES
              value: "2000"
            - name: SHARDS
              value: "16"
            - name: THREADS
              value: "4"
            - name: OUT
              value: /results
          command:
            - sh
            - -c
            - >-
              exec sweep "$FAMILY" --samples "$SAMPLES"
              --shard "$JOB_COMPLETION_INDEX/$SHARDS"
              --threads "$THREADS" --out "$OUT" --quiet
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
