apiVersion: apps/v1
kind: Deployment
metadata:
  name: paintbrush-renderer
spec:
  replicas: 1
  template:
    spec:
      containers:
        - name: renderer
          # Above RENDERER_MEMORY_BUDGET_MB (1536) in this overlay's settings.
          resources:
            requests:
              cpu: 500m
              memory: 2Gi
            limits:
              cpu: "2"
              memory: 2Gi
