# No Paintbrush process talks to the Kubernetes API, so no pod gets a token.
apiVersion: v1
kind: ServiceAccount
metadata:
  name: paintbrush
automountServiceAccountToken: false
