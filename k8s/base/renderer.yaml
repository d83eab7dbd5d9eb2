# Renderer pool: `paintbrush renderer` processes, each holding several edits' fields and
# optimizers in memory (within --memory-budget-mb). The coordinator opens an edit on one pod and
# keeps talking to it, so the Service is headless (the coordinator sees every pod).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: paintbrush-renderer
  labels:
    app.kubernetes.io/name: paintbrush
    app.kubernetes.io/component: renderer
spec:
  replicas: 2
  revisionHistoryLimit: 3
  selector:
    matchLabels:
      app.kubernetes.io/name: paintbrush
      app.kubernetes.io/component: renderer
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 1
      maxUnavailable: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: paintbrush
        app.kubernetes.io/component: renderer
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9102"
        prometheus.io/path: /metrics
    spec:
      serviceAccountName: paintbrush
      automountServiceAccountToken: false
      enableServiceLinks: false
      terminationGracePeriodSeconds: 35
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: paintbrush
              app.kubernetes.io/component: renderer
      containers:
        - name: renderer
          image: paintbrush
          imagePullPolicy: IfNotPresent
          args:
            - renderer
            - --port=50051
            - --metrics-port=9102
            - --memory-budget-mb=$(RENDERER_MEMORY_BUDGET_MB)
            - --grace-seconds=25
          env:
            - name: RENDERER_MEMORY_BUDGET_MB
              valueFrom:
                configMapKeyRef:
                  name: paintbrush-settings
                  key: RENDERER_MEMORY_BUDGET_MB
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: metrics
              containerPort: 9102
              protocol: TCP
          startupProbe:
            grpc:
              port: 50051
            periodSeconds: 2
            failureThreshold: 30
          readinessProbe:
            grpc:
              port: 50051
            periodSeconds: 5
            failureThreshold: 2
          # Generous: a restart loses every edit open in this pod (the coordinator resumes
          # them from their checkpoints elsewhere).
          livenessProbe:
            grpc:
              port: 50051
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 6
          # The memory limit sits above the edits' budget, leaving room for the process itself.
          resources:
            requests:
              cpu: "2"
              memory: 6Gi
            limits:
              cpu: "4"
              memory: 8Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir:
            sizeLimit: 1Gi
---
apiVersion: v1
kind: Service
metadata:
  name: paintbrush-renderer
  labels:
    app.kubernetes.io/name: paintbrush
    app.kubernetes.io/component: renderer
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: paintbrush
    app.kubernetes.io/component: renderer
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
    - name: metrics
      port: 9102
      targetPort: metrics
      appProtocol: http
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: paintbrush-renderer
  labels:
    app.kubernetes.io/name: paintbrush
    app.kubernetes.io/component: renderer
spec:
  maxUnavailable: 1
  unhealthyPodEvictionPolicy: AlwaysAllow
  selector:
    matchLabels:
      app.kubernetes.io/name: paintbrush
      app.kubernetes.io/component: renderer
