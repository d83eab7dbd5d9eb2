# The exported IF folders: if-stage1/ and if-stage2/ as written by
# `tools/export_deepfloyd_if.py OUT` (about 30 GB in float16). Fill it once, e.g. from a pod that
# mounts it read-write; scorers mount it read-only. For a single GPU node, a hostPath volume
# works too (docs/kubernetes.md).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: paintbrush-models
  labels:
    app.kubernetes.io/name: paintbrush
    app.kubernetes.io/component: models
spec:
  accessModes: ["ReadOnlyMany"]
  resources:
    requests:
      storage: 80Gi
