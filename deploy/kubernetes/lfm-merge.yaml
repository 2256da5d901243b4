# The merge of the sharded encode in lfm-encode.yaml: apply it once that
# Job is complete. It refuses parts that are missing (naming the shard
# indices to rerun) or that came from another capture or other options.
apiVersion: batch/v1
kind: Job
metadata:
  name: lfm-merge
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: ghcr.io/example/lfm:latest
          command: ["lfm", "merge", "/data/parts", "-o", "/data/out/model.lfm", "--capture", "/data/capture"]
          resources:
            requests: { cpu: "2", memory: 8Gi }
          volumeMounts:
            - { name: data, mountPath: /data }
      volumes:
        - name: data
          persistentVolumeClaim: { claimName: lfm-data }
