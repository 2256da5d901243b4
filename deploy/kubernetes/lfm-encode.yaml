# A sharded encode as a Kubernetes Indexed Job, and its merge as a second
# Job to apply once the first has completed. Not tested here (no cluster
# on the machines that build lfm): the Slurm job array in deploy/slurm/ is
# the tested path; this is the same division of work.
#
# Every pod mounts one ReadWriteMany volume (`lfm-data`) holding the
# capture under /data/capture and receiving the parts under /data/parts.
# Kubernetes gives each pod its index in JOB_COMPLETION_INDEX, which is the
# shard I of N = completions. A pod that fails is retried on its own
# (backoffLimitPerIndex), so one bad node costs one shard's time.
#
#   kubectl apply -f lfm-encode.yaml            # the shards
#   kubectl wait --for=condition=complete job/lfm-encode --timeout=24h
#   kubectl apply -f lfm-merge.yaml             # the merge
#
# The merged archive in /data/out/model.lfm is an ordinary file: copy it
# to object storage or a CDN and any viewer reads it by HTTP ranges.
apiVersion: batch/v1
kind: Job
metadata:
  name: lfm-encode
spec:
  completionMode: Indexed
  completions: 8          # N, the shard count
  parallelism: 8
  backoffLimitPerIndex: 2
  maxFailedIndexes: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: encode
          image: ghcr.io/example/lfm:latest   # an image with the lfm binary
          command: ["/bin/sh", "-c"]
          args:
            - >-
              exec lfm encode /data/capture
              --shard "$JOB_COMPLETION_INDEX/8"
              -o /data/parts
          resources:
            requests: { cpu: "4", memory: 16Gi }
            limits: { memory: 16Gi }
          volumeMounts:
            - { name: data, mountPath: /data }
      volumes:
        - name: data
          persistentVolumeClaim: { claimName: lfm-data }
