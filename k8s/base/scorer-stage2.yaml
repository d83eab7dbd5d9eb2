# Stage-2 scorer pool: `paintbrush scorer --stage 2` replicas behind a headless Service, so
# clients (coordinator, batch edits) resolve every pod and balance per request
# (dns:///paintbrush-stage2.NAMESPACE.svc.cluster.local:50051).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: paintbrush-stage2
  labels:
    app.kubernetes.io/name: paintbrush
    app.kubernetes.io/component: scorer
    paintbrush.io/stage: "2"
spec:
  # No replicas field: the HorizontalPodAutoscaler owns the count, and `kubectl apply` would
  # reset it on every deploy.
  revisionHistoryLimit: 3
  selector:
    matchLabels:
      app.kubernetes.io/name: paintbrush
      app.kubernetes.io/component: scorer
      paintbrush.io/stage: "2"
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 1
      maxUnavailable: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: paintbrush
        app.kubernetes.io/component: scorer
        paintbrush.io/stage: "2"
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9102"
        prometheus.io/path: /metrics
    spec:
      serviceAccountName: paintbrush
      automountServiceAccountToken: false
      enableServiceLinks: false
      # drain notice (5 s NOT_SERVING, clients move away) + 25 s for in-flight calls + slack.
      terminationGracePeriodSeconds: 40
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
              app.kubernetes.io/component: scorer
              paintbrush.io/stage: "2"
      containers:
        - name: scorer
          image: paintbrush
          imagePullPolicy: IfNotPresent
          args:
            - scorer
            - --stage=2
            - --backend=mock
            - --resolution=256
            - --lower-resolution=64
            - --port=50051
            - --metrics-port=9102
            - --max-batch=$(SCORER_MAX_BATCH)
            - --max-queue-delay-ms=$(SCORER_MAX_QUEUE_DELAY_MS)
            - --max-queue=$(SCORER_MAX_QUEUE)
            - --drain-notice-ms=5000
            - --grace-seconds=25
          env:
            - name: SCORER_MAX_BATCH
              valueFrom:
                configMapKeyRef:
                  name: paintbrush-settings
                  key: SCORER_MAX_BATCH
            - name: SCORER_MAX_QUEUE_DELAY_MS
              valueFrom:
                configMapKeyRef:
                  name: paintbrush-settings
                  key: SCORER_MAX_QUEUE_DELAY_MS
            - name: SCORER_MAX_QUEUE
              valueFrom:
                configMapKeyRef:
                  name: paintbrush-settings
                  key: SCORER_MAX_QUEUE
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: metrics
              containerPort: 9102
              protocol: TCP
          # Health is NOT_SERVING until the backend is loaded and a warm-up Score passed; the
          # startup probe holds liveness off until then (overlays size it for their model).
          startupProbe:
            grpc:
              port: 50051
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            grpc:
              port: 50051
            periodSeconds: 5
            failureThreshold: 2
          livenessProbe:
            grpc:
              port: 50051
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 6
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
            limits:
              cpu: "2"
              memory: 2Gi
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
  name: paintbrush-stage2
  labels:
    app.kubernetes.io/name: paintbrush
    app.kubernetes.io/component: scorer
    paintbrush.io/stage: "2"
spec:
  # Headless: DNS returns every ready pod, and the gRPC clients round-robin over them (a
  # ClusterIP would pin each long-lived HTTP/2 connection to one pod).
  clusterIP: None
  selector:
    app.kubernetes.io/name: paintbrush
    app.kubernetes.io/component: scorer
    paintbrush.io/stage: "2"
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
# Scales on how long requests wait in the dynamic batcher: the p90 of
# paintbrush_scorer_queue_duration_seconds per pod, served to the HPA by prometheus-adapter
# (rule in ../monitoring). Waiting, not CPU, is what a saturated GPU shows.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: paintbrush-stage2
  labels:
    app.kubernetes.io/name: paintbrush
    app.kubernetes.io/component: scorer
    paintbrush.io/stage: "2"
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: paintbrush-stage2
  minReplicas: 1
  maxReplicas: 8
  metrics:
    - type: Pods
      pods:
        metric:
          name: paintbrush_scorer_queue_duration_seconds_p90
        target:
          type: AverageValue
          averageValue: 250m
  behavior:
    scaleUp:
      stabilizationWindowSeconds: 0
      policies:
        - type: Pods
          value: 2
          periodSeconds: 60
    # Slow to shrink: a new replica has to load its model again.
    scaleDown:
      stabilizationWindowSeconds: 300
      policies:
        - type: Pods
          value: 1
          periodSeconds: 120
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: paintbrush-stage2
  labels:
    app.kubernetes.io/name: paintbrush
    app.kubernetes.io/component: scorer
    paintbrush.io/stage: "2"
spec:
  # One pod at a time: with a single replica a drain still proceeds (clients retry).
  maxUnavailable: 1
  # A pod still loading its model may be evicted; it serves nothing yet.
  unhealthyPodEvictionPolicy: AlwaysAllow
  selector:
    matchLabels:
      app.kubernetes.io/name: paintbrush
      app.kubernetes.io/component: scorer
      paintbrush.io/stage: "2"
