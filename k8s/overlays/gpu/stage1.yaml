# IF-I-XL (64x64) with its T5-XXL encoder, held in float32
# (docs/torchscript-backend.md).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: paintbrush-stage1
spec:
  template:
    spec:
      containers:
        - name: scorer
          args:
            - scorer
            - --stage=1
            - --backend=torchscript
            - --model=/models/if-stage1
            - --resolution=64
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
              memory: 40Gi
              nvidia.com/gpu: 1
            limits:
              cpu: "8"
              memory: 56Gi
              nvidia.com/gpu: 1
