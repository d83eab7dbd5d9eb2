# One folder per index (edit-<i>/): the edit's outputs and its checkpoints. ReadWriteMany
# because parallel indices may land on different nodes.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: paintbrush-batch-output
  labels:
    app.kubernetes.io/name: paintbrush
    app.kubernetes.io/component: batch-edit
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 10Gi
