apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: paintbrush-coordinator-data
spec:
  resources:
    requests:
      storage: 2Gi
