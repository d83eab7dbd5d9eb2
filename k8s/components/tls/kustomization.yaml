# Optional: TLS on every gRPC link, mutual TLS from the coordinator to the scorer pools and the
# renderers, and bearer tokens on EditService (docs/security.md). Nothing uses it by default;
# apply it on top of a rendered overlay, e.g. a kustomization of your own with
#   resources: [../../overlays/cpu]
#   components: [../../components/tls]
# It mounts Secrets that you create (cert-manager Certificates or `kubectl create secret`):
#   paintbrush-scorer-tls, paintbrush-renderer-tls, paintbrush-coordinator-tls: tls.crt, tls.key
#     and ca.crt each (the coordinator's certificate also serves as its client certificate);
#   paintbrush-edit-tokens: `tokens`, the bearer tokens EditService accepts, one per line.
# The kubelet's gRPC probes speak plaintext, so the probes become TCP checks of the gRPC port.
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component
patches:
  # Scorers admit only clients with a certificate from ca.crt: the coordinator's.
  - target:
      kind: Deployment
      labelSelector: app.kubernetes.io/component=scorer
    patch: |-
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --tls-cert=/etc/paintbrush/tls/tls.crt
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --tls-key=/etc/paintbrush/tls/tls.key
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --tls-client-ca=/etc/paintbrush/tls/ca.crt
      - op: add
        path: /spec/template/spec/containers/0/volumeMounts/-
        value:
          name: tls
          mountPath: /etc/paintbrush/tls
          readOnly: true
      - op: add
        path: /spec/template/spec/volumes/-
        value:
          name: tls
          secret:
            secretName: paintbrush-scorer-tls
            defaultMode: 288  # 0440: the pod's fsGroup reads it
      - op: remove
        path: /spec/template/spec/containers/0/startupProbe/grpc
      - op: add
        path: /spec/template/spec/containers/0/startupProbe/tcpSocket
        value:
          port: grpc
      - op: remove
        path: /spec/template/spec/containers/0/readinessProbe/grpc
      - op: add
        path: /spec/template/spec/containers/0/readinessProbe/tcpSocket
        value:
          port: grpc
      - op: remove
        path: /spec/template/spec/containers/0/livenessProbe/grpc
      - op: add
        path: /spec/template/spec/containers/0/livenessProbe/tcpSocket
        value:
          port: grpc
  - target:
      kind: Deployment
      name: paintbrush-renderer
    patch: |-
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --tls-cert=/etc/paintbrush/tls/tls.crt
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --tls-key=/etc/paintbrush/tls/tls.key
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --tls-client-ca=/etc/paintbrush/tls/ca.crt
      - op: add
        path: /spec/template/spec/containers/0/volumeMounts/-
        value:
          name: tls
          mountPath: /etc/paintbrush/tls
          readOnly: true
      - op: add
        path: /spec/template/spec/volumes/-
        value:
          name: tls
          secret:
            secretName: paintbrush-renderer-tls
            defaultMode: 288  # 0440: the pod's fsGroup reads it
      - op: remove
        path: /spec/template/spec/containers/0/startupProbe/grpc
      - op: add
        path: /spec/template/spec/containers/0/startupProbe/tcpSocket
        value:
          port: grpc
      - op: remove
        path: /spec/template/spec/containers/0/readinessProbe/grpc
      - op: add
        path: /spec/template/spec/containers/0/readinessProbe/tcpSocket
        value:
          port: grpc
      - op: remove
        path: /spec/template/spec/containers/0/livenessProbe/grpc
      - op: add
        path: /spec/template/spec/containers/0/livenessProbe/tcpSocket
        value:
          port: grpc
  # EditService over TLS with bearer tokens (clients outside the cluster hold tokens, not
  # certificates; add --tls-client-ca to require both); mutual TLS to renderers and scorers.
  - target:
      kind: Deployment
      name: paintbrush-coordinator
    patch: |-
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --tls-cert=/etc/paintbrush/tls/tls.crt
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --tls-key=/etc/paintbrush/tls/tls.key
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --tls-ca=/etc/paintbrush/tls/ca.crt
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --tls-client-cert=/etc/paintbrush/tls/tls.crt
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --tls-client-key=/etc/paintbrush/tls/tls.key
      - op: add
        path: /spec/template/spec/containers/0/args/-
        value: --token-file=/etc/paintbrush/tokens/tokens
      - op: add
        path: /spec/template/spec/containers/0/volumeMounts/-
        value:
          name: tls
          mountPath: /etc/paintbrush/tls
          readOnly: true
      - op: add
        path: /spec/template/spec/volumes/-
        value:
          name: tls
          secret:
            secretName: paintbrush-coordinator-tls
            defaultMode: 288  # 0440: the pod's fsGroup reads it
      - op: add
        path: /spec/template/spec/containers/0/volumeMounts/-
        value:
          name: tokens
          mountPath: /etc/paintbrush/tokens
          readOnly: true
      - op: add
        path: /spec/template/spec/volumes/-
        value:
          name: tokens
          secret:
            secretName: paintbrush-edit-tokens
            defaultMode: 288  # 0440: the pod's fsGroup reads it
      - op: remove
        path: /spec/template/spec/containers/0/startupProbe/grpc
      - op: add
        path: /spec/template/spec/containers/0/startupProbe/tcpSocket
        value:
          port: grpc
      - op: remove
        path: /spec/template/spec/containers/0/readinessProbe/grpc
      - op: add
        path: /spec/template/spec/containers/0/readinessProbe/tcpSocket
        value:
          port: grpc
      - op: remove
        path: /spec/template/spec/containers/0/livenessProbe/grpc
      - op: add
        path: /spec/template/spec/containers/0/livenessProbe/tcpSocket
        value:
          port: grpc
