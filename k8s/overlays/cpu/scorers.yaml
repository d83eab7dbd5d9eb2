# A mock stage is a few array passes per view.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: scorers
spec:
  template:
    spec:
      containers:
        - name: scorer
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
            limits:
              cpu: "1"
              memory: 512Mi
