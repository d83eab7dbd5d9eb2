# Optional: TLS on every gRPC link, mutual TLS from the coordinator to the scorer pools and the
# renderers, and bearer tokens on EditService (docs/security.md). Nothing uses it by default;
# apply it on top of a rendered overlay, e.g. a kustomization of your own with
#   resources: [../../overlays/cpu]
#   components: [../../components/tls]
# It mounts Secrets that you create (cert-manager Certificates or `kubectl create secret`):
#   paintbrush-scorer-tls, paintbrush-renderer-tls, paintbrush-coordinator-tls: tls.crt, tls.key
#     and ca.crt each; each certificate is also its pod's client certificate (the coordinator's
#     calls, the scorers' and renderers' own health probes), so it needs both usages;
#   paintbrush-edit-tokens: `tokens`, the bearer tokens EditService accepts, one per line.
# The kubelet's gRPC probes speak plaintext, so startup and readiness become exec probes running
# `paintbrush health` with the pod's own certificate, and liveness a TCP check of the gRPC port.
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component
patches:
  # Scorers admit only clients with a certificate from ca.crt: the coordinator's, and their own
  # probes'. POD_NAMESPACE: for the probes' server name.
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
      - op: add
        path: /spec/template/spec/containers/0/env/-
        value:
          name: POD_NAMESPACE
          valueFrom:
            fieldRef:
              fieldPath: metadata.namespace
      # Startup and readiness: exec probes, per Deployment at the end.
      - op: remove
        path: /spec/template/spec/containers/0/startupProbe/grpc
      - op: remove
        path: /spec/template/spec/containers/0/readinessProbe/grpc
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
      - op: add
        path: /spec/template/spec/containers/0/env/-
        value:
          name: POD_NAMESPACE
          valueFrom:
            fieldRef:
              fieldPath: metadata.namespace
      # Startup and readiness: exec probes, per Deployment at the end.
      - op: remove
        path: /spec/template/spec/containers/0/startupProbe/grpc
      - op: remove
        path: /spec/template/spec/containers/0/readinessProbe/grpc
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
      # Startup and readiness: exec probes, per Deployment at the end.
      - op: remove
        path: /spec/template/spec/containers/0/startupProbe/grpc
      - op: remove
        path: /spec/template/spec/containers/0/readinessProbe/grpc
      - op: remove
        path: /spec/template/spec/containers/0/livenessProbe/grpc
      - op: add
        path: /spec/template/spec/containers/0/livenessProbe/tcpSocket
        value:
          port: grpc
  # Startup and readiness: the server's own grpc.health.v1 answer over TLS, from inside the pod,
  # for the name its Service is dialled by (the certificate must carry it). The kubelet does not
  # expand $(POD_NAMESPACE) in exec probes, hence the shell. One process per probe, so a timeout
  # above the binary's start-up.
  - target:
      kind: Deployment
      name: paintbrush-stage1
    patch: |-
      - op: add
        path: /spec/template/spec/containers/0/readinessProbe/exec
        value:
          command:
            - /bin/sh
            - -c
            - >-
              exec /usr/local/bin/paintbrush health --address=127.0.0.1:50051
              --service=paintbrush.v1.Scorer --timeout-ms=4000
              --tls-ca=/etc/paintbrush/tls/ca.crt
              --tls-client-cert=/etc/paintbrush/tls/tls.crt
              --tls-client-key=/etc/paintbrush/tls/tls.key
              --tls-server-name=paintbrush-stage1.${POD_NAMESPACE}.svc.cluster.local
      - op: copy
        from: /spec/template/spec/containers/0/readinessProbe/exec
        path: /spec/template/spec/containers/0/startupProbe/exec
      - op: add
        path: /spec/template/spec/containers/0/readinessProbe/timeoutSeconds
        value: 5
      - op: add
        path: /spec/template/spec/containers/0/startupProbe/timeoutSeconds
        value: 5
  - target:
      kind: Deployment
      name: paintbrush-stage2
    patch: |-
      - op: add
        path: /spec/template/spec/containers/0/readinessProbe/exec
        value:
          command:
            - /bin/sh
            - -c
            - >-
              exec /usr/local/bin/paintbrush health --address=127.0.0.1:50051
              --service=paintbrush.v1.Scorer --timeout-ms=4000
              --tls-ca=/etc/paintbrush/tls/ca.crt
              --tls-client-cert=/etc/paintbrush/tls/tls.crt
              --tls-client-key=/etc/paintbrush/tls/tls.key
              --tls-server-name=paintbrush-stage2.${POD_NAMESPACE}.svc.cluster.local
      - op: copy
        from: /spec/template/spec/containers/0/readinessProbe/exec
        path: /spec/template/spec/containers/0/startupProbe/exec
      - op: add
        path: /spec/template/spec/containers/0/readinessProbe/timeoutSeconds
        value: 5
      - op: add
        path: /spec/template/spec/containers/0/startupProbe/timeoutSeconds
        value: 5
  - target:
      kind: Deployment
      name: paintbrush-renderer
    patch: |-
      - op: add
        path: /spec/template/spec/containers/0/readinessProbe/exec
        value:
          command:
            - /bin/sh
            - -c
            - >-
              exec /usr/local/bin/paintbrush health --address=127.0.0.1:50051
              --service=paintbrush.v1.Renderer --timeout-ms=4000
              --tls-ca=/etc/paintbrush/tls/ca.crt
              --tls-client-cert=/etc/paintbrush/tls/tls.crt
              --tls-client-key=/etc/paintbrush/tls/tls.key
              --tls-server-name=paintbrush-renderer.${POD_NAMESPACE}.svc.cluster.local
      - op: copy
        from: /spec/template/spec/containers/0/readinessProbe/exec
        path: /spec/template/spec/containers/0/startupProbe/exec
      - op: add
        path: /spec/template/spec/containers/0/readinessProbe/timeoutSeconds
        value: 5
      - op: add
        path: /spec/template/spec/containers/0/startupProbe/timeoutSeconds
        value: 5
  # EditService takes clients without certificates, so its probe needs only the CA.
  - target:
      kind: Deployment
      name: paintbrush-coordinator
    patch: |-
      - op: add
        path: /spec/template/spec/containers/0/readinessProbe/exec
        value:
          command:
            - /bin/sh
            - -c
            - >-
              exec /usr/local/bin/paintbrush health --address=127.0.0.1:50050
              --service=paintbrush.v1.EditService --timeout-ms=4000
              --tls-ca=/etc/paintbrush/tls/ca.crt
              --tls-server-name=paintbrush-coordinator.${POD_NAMESPACE}.svc.cluster.local
      - op: copy
        from: /spec/template/spec/containers/0/readinessProbe/exec
        path: /spec/template/spec/containers/0/startupProbe/exec
      - op: add
        path: /spec/template/spec/containers/0/readinessProbe/timeoutSeconds
        value: 5
      - op: add
        path: /spec/template/spec/containers/0/startupProbe/timeoutSeconds
        value: 5
