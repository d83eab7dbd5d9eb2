# What the scorer HPAs need from the monitoring stack: prometheus-adapter rules that turn the
# scorers' queue-time histogram into the per-pod metric the HPAs scale on. The ConfigMap has the
# name and key the upstream prometheus-adapter manifests mount (monitoring/adapter-config,
# config.yaml); with the Helm chart, put the same rule under rules.custom instead.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: monitoring
configMapGenerator:
  - name: adapter-config
    files:
      - config.yaml=prometheus-adapter-rules.yaml
    options:
      disableNameSuffixHash: true
      labels:
        app.kubernetes.io/part-of: paintbrush
