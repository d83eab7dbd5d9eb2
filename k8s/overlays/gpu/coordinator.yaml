# The coordinator starts serving once both scorer pools answer, i.e. after the models loaded:
# its startup probe covers two COORDINATOR_CONNECT_TIMEOUT_SECONDS (1800 s here).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: paintbrush-coordinator
spec:
  template:
    spec:
      containers:
        - name: coordinator
          startupProbe:
            periodSeconds: 10
            failureThreshold: 370
