# The monitoring side of Paintbrush as ConfigMaps in the `monitoring` namespace:
#   paintbrush-grafana-dashboard   the Grafana dashboard; the label is the one Grafana's dashboard
#                                  sidecar (kube-prometheus-stack) loads ConfigMaps by
#   paintbrush-prometheus-config   a Prometheus configuration with the Paintbrush scrape job
# `kubectl apply -k k8s/dashboards`, or import paintbrush-dashboard.json by hand (docs/metrics.md).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: monitoring
generatorOptions:
  disableNameSuffixHash: true
  labels:
    app.kubernetes.io/part-of: paintbrush
configMapGenerator:
  - name: paintbrush-grafana-dashboard
    files:
      - paintbrush-dashboard.json
    options:
      labels:
        grafana_dashboard: "1"
  - name: paintbrush-prometheus-config
    files:
      - prometheus.yml
