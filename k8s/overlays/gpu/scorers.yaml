# What both IF stages share: the CUDA image, the GPU taint, the model volume, slow start, slow
# drain.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: scorers
spec:
  template:
    spec:
      # drain notice 10 s + 60 s for in-flight forward passes + slack.
      terminationGracePeriodSeconds: 80
      tolerations:
        - key: nvidia.com/gpu
          operator: Exists
          effect: NoSchedule
      containers:
        - name: scorer
          # The CUDA image (Dockerfile target runtime-cuda; kustomization.yaml maps the name).
          # The CPU image would refuse device=cuda:0 at start: its Debian LibTorch has no CUDA.
          image: paintbrush-cuda
          # Loading T5-XXL and a UNet from the volume takes minutes: up to 30 min here.
          startupProbe:
            grpc:
              port: 50051
            periodSeconds: 10
            failureThreshold: 180
          volumeMounts:
            - name: models
              mountPath: /models
              readOnly: true
      volumes:
        - name: models
          persistentVolumeClaim:
            claimName: paintbrush-models
            readOnly: true
