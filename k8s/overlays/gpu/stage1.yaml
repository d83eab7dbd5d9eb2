# IF-I-XL (64x64): the UNet in float16 on one GPU, its T5-XXL encoder in float32 in host
# memory (sizing: docs/torchscript-backend.md).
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
            # The UNet on the pod's GPU in float16 (a folder exported with --compute-dtype
            # float16); T5-XXL stays on the CPU in float32.
            - --param=device=cuda:0
            - --param=dtype=fp16
          resources:
            requests:
              cpu: "4"
              memory: 24Gi
              nvidia.com/gpu: 1
            limits:
              cpu: "8"
              memory: 32Gi
              nvidia.com/gpu: 1
