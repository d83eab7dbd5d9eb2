# Every Paintbrush pod meets the "restricted" Pod Security Standard; enforce it.
apiVersion: v1
kind: Namespace
metadata:
  name: paintbrush
  labels:
    pod-security.kubernetes.io/enforce: restricted
    pod-security.kubernetes.io/warn: restricted
