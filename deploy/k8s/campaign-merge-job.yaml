# The merge of deploy/k8s/campaign-job.yaml's shards (apply once that Job is complete): checks
# they are one campaign with every seed recorded once, writes /out/merged/summary.json and plots.
apiVersion: batch/v1
kind: Job
metadata:
  name: ehc-campaign-merge
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: ehc:latest
          command: ["/bin/sh", "-c"]
          # The shard folders /out/shard-0 .. /out/shard-19 (completions - 1).
          args:
            - exec ehc campaign merge $(seq -f /out/shard-%g 0 19) --out /out/merged
          resources:
            requests: {cpu: "1", memory: 2Gi}
            limits: {cpu: "1", memory: 2Gi}
          volumeMounts:
            - {name: out, mountPath: /out}
      volumes:
        - name: out
          persistentVolumeClaim: {claimName: ehc-campaign-out}
