# Prometheus scrape configuration for Paintbrush on Kubernetes (docs/metrics.md).
#
# Discovers pods and scrapes those that opt in through annotations on the pod template:
#   prometheus.io/scrape: "true"     required; any other value (or none) is not scraped
#   prometheus.io/port: "9102"       the --metrics-port of the process
#   prometheus.io/path: /metrics     optional, /metrics by default
#   prometheus.io/scheme: http       optional, http by default
# Every series gets the labels namespace, pod and app (the pod's app.kubernetes.io/component
# label, else its app label), which the dashboard and the prometheus-adapter rules select on.
#
# Prometheus needs RBAC to get/list/watch pods in the namespaces it discovers. Either use this
# file as Prometheus' whole configuration or paste the job into an existing one.
global:
  scrape_interval: 15s
  scrape_timeout: 10s
  evaluation_interval: 15s

scrape_configs:
  - job_name: paintbrush
    kubernetes_sd_configs:
      - role: pod
        # Uncomment to discover only the namespaces Paintbrush runs in.
        # namespaces:
        #   names: [paintbrush]
    relabel_configs:
      - source_labels: [__meta_kubernetes_pod_annotation_prometheus_io_scrape]
        action: keep
        regex: "true"
      # Finished pods (batch edits) keep their annotations but serve nothing.
      - source_labels: [__meta_kubernetes_pod_phase]
        action: drop
        regex: Succeeded|Failed
      - source_labels: [__meta_kubernetes_pod_annotation_prometheus_io_scheme]
        action: replace
        regex: (https?)
        target_label: __scheme__
      - source_labels: [__meta_kubernetes_pod_annotation_prometheus_io_path]
        action: replace
        regex: (.+)
        target_label: __metrics_path__
      # Role pod yields one target per declared container port; all of them are rewritten to
      # the annotated port here, and Prometheus merges the identical targets into one.
      - source_labels:
          - __meta_kubernetes_pod_annotation_prometheus_io_port
          - __meta_kubernetes_pod_ip
        action: replace
        regex: (\d+);(\d+\.\d+\.\d+\.\d+)
        replacement: $2:$1
        target_label: __address__
      - source_labels:
          - __meta_kubernetes_pod_annotation_prometheus_io_port
          - __meta_kubernetes_pod_ip
        action: replace
        regex: (\d+);([0-9A-Fa-f]*:[0-9A-Fa-f:.]*)
        replacement: "[$2]:$1"
        target_label: __address__
      - source_labels: [__meta_kubernetes_namespace]
        target_label: namespace
      - source_labels: [__meta_kubernetes_pod_name]
        target_label: pod
      - source_labels: [__meta_kubernetes_pod_label_app]
        regex: (.+)
        target_label: app
      - source_labels: [__meta_kubernetes_pod_label_app_kubernetes_io_component]
        regex: (.+)
        target_label: app
