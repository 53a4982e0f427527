# Merges the shards cluster/sweep-job.yaml wrote to the volume
# `sweep-results` into /results/merged (rows, aggregate, page). Apply it
# when that Job is complete; its log has the aggregate's table, or names
# the shards that are missing or incomplete and the command that reruns
# each (run it in a pod of the same image with the volume mounted).
#
#   kubectl apply -f cluster/sweep-merge-job.yaml
#   kubectl wait --for=condition=complete --timeout=1h job/arm-sweep-merge
#   kubectl logs job/arm-sweep-merge
apiVersion: batch/v1
kind: Job
metadata:
  name: arm-sweep-merge
spec:
  completions: 1
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example/nmpc-sweep:latest
          env:
            - name: OUT
              value: /results
          command:
            - sh
            - -c
            - >-
              exec sweep --merge "$OUT" --out "$OUT/merged"
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
          volumeMounts:
            - name: results
              mountPath: /results
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: sweep-results
