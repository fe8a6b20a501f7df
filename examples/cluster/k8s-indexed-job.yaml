# A fault campaign as a Kubernetes Indexed Job: one pod per shard (completionIndex 0..N-1 is
# shard K = index + 1 of N), all writing to one shared volume; then a merge Job.
#
#   kubectl apply -f examples/cluster/k8s-indexed-job.yaml
#   kubectl wait --for=condition=complete job/sbw-campaign --timeout=2h
#   kubectl apply -f examples/cluster/k8s-indexed-job.yaml -l step=merge   (or the second document)
#
# The image needs `sbw` on its PATH and the repository's campaigns/ and scenarios/ (e.g. built
# from the repository with `cargo install --path supervisor`). A pod that is restarted
# (eviction, node loss; backoffLimitPerIndex) resumes its shard from the journal on the volume.
apiVersion: batch/v1
kind: Job
metadata:
  name: sbw-campaign
  labels: {step: shards}
spec:
  completionMode: Indexed
  completions: 8          # N shards
  parallelism: 8
  backoffLimitPerIndex: 3
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: sbw-cosim:latest
          workingDir: /src/sbw-cosim
          resources:
            requests: {cpu: "2", memory: 256Mi}
            limits: {cpu: "2", memory: 512Mi}
          env:
            - name: N
              value: "8"
            - name: CAMPAIGN
              value: campaigns/fault-matrix-1000.toml
          command: ["/bin/sh", "-c"]
          args:
            - |
              set -e
              K=$((JOB_COMPLETION_INDEX + 1))
              # --resume: a restarted pod keeps its shard's finished rows
              # exit 1 = some variant failed its criteria; the shard is still complete
              sbw campaign "$CAMPAIGN" --shard "$K/$N" --jobs 2 --resume --out /results/shard-$K || [ $? -eq 1 ]
          volumeMounts:
            - {name: results, mountPath: /results}
      volumes:
        - name: results
          persistentVolumeClaim: {claimName: sbw-campaign-results}   # ReadWriteMany
---
apiVersion: batch/v1
kind: Job
metadata:
  name: sbw-campaign-merge
  labels: {step: merge}
spec:
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: sbw-cosim:latest
          command: ["/bin/sh", "-c"]
          # exit 2: a shard missing, unfinished or foreign (the log names it)
          args: ["sbw campaign merge /results/shard-* --out /results/merged || [ $? -eq 1 ]"]
          volumeMounts:
            - {name: results, mountPath: /results}
      volumes:
        - name: results
          persistentVolumeClaim: {claimName: sbw-campaign-results}
