# IF-II-L (256x256 over 64x64) with its T5-XXL encoder, held in float32
# (docs/torchscript-backend.md).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: paintbrush-stage2
spec:
  template:
    spec:
      containers:
        - name: scorer
          args:
            - scorer
            - --stage=2
            - --backend=torchscript
            - --model=/models/if-stage2
            - --resolution=256
            - --lower-resolution=64
            - --port=50051
            - --metrics-port=9102
            - --max-batch=$(SCORER_MAX_BATCH)
            - --max-queue-delay-ms=$(SCORER_MAX_QUEUE_DELAY_MS)
            - --max-queue=$(SCORER_MAX_QUEUE)
            - --drain-notice-ms=10000
            - --grace-seconds=60
          resources:
            requests:
              cpu: "4"
              memory: 28Gi
              nvidia.com/gpu: 1
            limits:
              cpu: "8"
              memory: 40Gi
              nvidia.com/gpu: 1
