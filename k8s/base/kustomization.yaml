# The whole Paintbrush service, namespace-agnostic: two scorer pools (one per cascade stage),
# the renderer pool, the coordinator and the network policies. Deploy an overlay
# (../overlays/cpu or ../overlays/gpu), not this directory on its own.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
  - pairs:
      app.kubernetes.io/part-of: paintbrush
    includeTemplates: true
resources:
  - service-account.yaml
  - scorer-stage1.yaml
  - scorer-stage2.yaml
  - renderer.yaml
  - coordinator.yaml
  - network-policies.yaml
# Tunables the containers read as $(VAR) in their args; overlays merge their own values. The
# name gets a content hash, so changing a value rolls the pods that use it.
configMapGenerator:
  - name: paintbrush-settings
    literals:
      - SCORER_MAX_BATCH=16
      - SCORER_MAX_QUEUE_DELAY_MS=2
      - SCORER_MAX_QUEUE=256
      - RENDERER_MEMORY_BUDGET_MB=6144
      - COORDINATOR_MAX_RUNNING=8
      - COORDINATOR_CONNECT_TIMEOUT_SECONDS=120
images:
  - name: paintbrush
    newTag: 0.1.0
