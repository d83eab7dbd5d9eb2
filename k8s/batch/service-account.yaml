apiVersion: v1
kind: ServiceAccount
metadata:
  name: paintbrush-batch
automountServiceAccountToken: false
