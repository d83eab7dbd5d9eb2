# Ingress is closed by default; each policy below opens one path. Egress stays open (DNS, peers).
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: paintbrush-default-deny-ingress
spec:
  podSelector: {}
  policyTypes: ["Ingress"]
---
# Clients (any pod, any namespace, or an ingress controller) reach the coordinator's API.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: paintbrush-coordinator-ingress
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: paintbrush
      app.kubernetes.io/component: coordinator
  policyTypes: ["Ingress"]
  ingress:
    - ports:
        - port: grpc
          protocol: TCP
---
# Renderers hold edits' state: only the coordinator drives them.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: paintbrush-renderer-ingress
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: paintbrush
      app.kubernetes.io/component: renderer
  policyTypes: ["Ingress"]
  ingress:
    - from:
        - podSelector:
            matchLabels:
              app.kubernetes.io/name: paintbrush
              app.kubernetes.io/component: coordinator
      ports:
        - port: grpc
          protocol: TCP
---
# Scorers answer the coordinator and the batch edit jobs (../batch), nobody else.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: paintbrush-scorer-ingress
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: paintbrush
      app.kubernetes.io/component: scorer
  policyTypes: ["Ingress"]
  ingress:
    - from:
        - podSelector:
            matchExpressions:
              - key: app.kubernetes.io/name
                operator: In
                values: ["paintbrush"]
              - key: app.kubernetes.io/component
                operator: In
                values: ["coordinator", "batch-edit"]
      ports:
        - port: grpc
          protocol: TCP
---
# Prometheus (namespace "monitoring", pods app.kubernetes.io/name=prometheus) scrapes every
# Paintbrush pod's metrics port; overlays patch the selectors for another setup.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: paintbrush-metrics-ingress
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: paintbrush
  policyTypes: ["Ingress"]
  ingress:
    - from:
        - namespaceSelector:
            matchLabels:
              kubernetes.io/metadata.name: monitoring
          podSelector:
            matchLabels:
              app.kubernetes.io/name: prometheus
      ports:
        - port: metrics
          protocol: TCP
