# Paintbrush with DeepFloyd IF scorers (the `torchscript` backend) on GPU nodes: the exported
# model folders (tools/export_deepfloyd_if.py --compute-dtype float16 --device cuda) on a read-only
# volume, one GPU per scorer pod running the CUDA image with device=cuda:0, startup probes long
# enough to load tens of GB of weights.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: paintbrush
resources:
  - namespace.yaml
  - models-volume.yaml
  - ../../base
# The scorer pods run the CUDA image (docker build --target runtime-cuda -t paintbrush:0.1.0-cuda .);
# the coordinator and renderers keep the CPU image.
images:
  - name: paintbrush-cuda
    newName: paintbrush
    newTag: 0.1.0-cuda
configMapGenerator:
  - name: paintbrush-settings
    behavior: merge
    literals:
      # A UNet forward takes seconds: wait longer for fuller batches, queue less.
      - SCORER_MAX_BATCH=8
      - SCORER_MAX_QUEUE_DELAY_MS=20
      - SCORER_MAX_QUEUE=64
      # The coordinator waits for the scorers to load their models.
      - COORDINATOR_CONNECT_TIMEOUT_SECONDS=1800
patches:
  - path: scorers.yaml
    target:
      kind: Deployment
      labelSelector: app.kubernetes.io/component=scorer
  - path: stage1.yaml
  - path: stage2.yaml
  - path: coordinator.yaml
  # One GPU per replica; the target allows for seconds-long forward passes.
  - target:
      kind: HorizontalPodAutoscaler
    patch: |-
      - op: replace
        path: /spec/maxReplicas
        value: 4
      - op: replace
        path: /spec/metrics/0/pods/target/averageValue
        value: "2"
