# Custom metrics API rules for prometheus-adapter. Prometheus must label each scraped series with
# the pod's `namespace` and `pod` (the usual kubernetes_sd relabelling).
rules:
  # p90 of the time a Score request waited in the dynamic batcher, per scorer pod, over 2 min.
  - seriesQuery: 'paintbrush_scorer_queue_duration_seconds_bucket{namespace!="",pod!=""}'
    resources:
      overrides:
        namespace: {resource: namespace}
        pod: {resource: pod}
    name:
      matches: "^paintbrush_scorer_queue_duration_seconds_bucket$"
      as: "paintbrush_scorer_queue_duration_seconds_p90"
    metricsQuery: >-
      histogram_quantile(0.9,
      sum by (<<.GroupBy>>, le) (rate(<<.Series>>{<<.LabelMatchers>>}[2m])))
