# An `ehc campaign` as a Kubernetes Indexed Job: `completions` pods, each one shard
# (`--shard auto` reads JOB_COMPLETION_INDEX; EHC_SHARD_COUNT must equal `completions`), each
# writing its shard folder on a shared ReadWriteMany volume; then the merge Job below.
#   kubectl apply -f deploy/k8s/campaign-job.yaml          # the shards (and the volume claim)
#   kubectl wait --for=condition=complete job/ehc-campaign --timeout=24h
#   kubectl apply -f deploy/k8s/campaign-merge-job.yaml    # the merge, into /out/merged
# A pod that is evicted or preempted is retried (backoffLimitPerIndex) and resumes its shard:
# --resume skips the runs already in its runs.jsonl, and Kubernetes' SIGTERM (then SIGKILL after
# terminationGracePeriodSeconds) loses at most the runs in progress.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: ehc-campaign-out
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 20Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: ehc-campaign
spec:
  completionMode: Indexed
  completions: 20            # shards; keep EHC_SHARD_COUNT equal
  parallelism: 20
  backoffLimitPerIndex: 3
  maxFailedIndexes: 0
  template:
    spec:
      restartPolicy: Never
      terminationGracePeriodSeconds: 30
      containers:
        - name: shard
          image: ehc:latest   # built from the repository's Dockerfile, pushed to your registry
          args:
            - campaign
            - --runs=100000
            - --seed=1
            - --shard=auto
            - --resume
            - --no-plots
            - --jobs=4
            - --out=/out/shard-$(JOB_COMPLETION_INDEX)
          env:
            - name: EHC_SHARD_COUNT
              value: "20"
          resources:
            requests: {cpu: "4", memory: 4Gi}
            limits: {cpu: "4", memory: 4Gi}
          volumeMounts:
            - {name: out, mountPath: /out}
      volumes:
        - name: out
          persistentVolumeClaim: {claimName: ehc-campaign-out}
