# Paintbrush on CPU nodes with the analytic mock scorers: small requests, a handful of
# replicas. For trying the whole service (and the batch job) on any cluster, kind included.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: paintbrush
resources:
  - namespace.yaml
  - ../../base
configMapGenerator:
  - name: paintbrush-settings
    behavior: merge
    literals:
      - SCORER_MAX_BATCH=8
      - RENDERER_MEMORY_BUDGET_MB=1536
      - COORDINATOR_MAX_RUNNING=2
patches:
  - path: scorers.yaml
    target:
      kind: Deployment
      labelSelector: app.kubernetes.io/component=scorer
  - path: renderer.yaml
  - path: coordinator.yaml
  - target:
      kind: HorizontalPodAutoscaler
    patch: |-
      - op: replace
        path: /spec/maxReplicas
        value: 3
