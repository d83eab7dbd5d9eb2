# The coordinator: the clients' entry point (EditService), driving renderers and scorer pools.
# One replica, because its job store on the volume has a single writer; Recreate, because the
# ReadWriteOnce volume cannot be mounted by the old and the new pod at once.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: paintbrush-coordinator
  labels:
    app.kubernetes.io/name: paintbrush
    app.kubernetes.io/component: coordinator
spec:
  replicas: 1
  revisionHistoryLimit: 3
  selector:
    matchLabels:
      app.kubernetes.io/name: paintbrush
      app.kubernetes.io/component: coordinator
  strategy:
    type: Recreate
  template:
    metadata:
      labels:
        app.kubernetes.io/name: paintbrush
        app.kubernetes.io/component: coordinator
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9102"
        prometheus.io/path: /metrics
    spec:
      serviceAccountName: paintbrush
      automountServiceAccountToken: false
      enableServiceLinks: false
      # On SIGTERM running edits checkpoint and stay queued: 30 s for calls, then checkpoints.
      terminationGracePeriodSeconds: 60
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        fsGroupChangePolicy: OnRootMismatch
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: coordinator
          image: paintbrush
          imagePullPolicy: IfNotPresent
          # Peers are named by fully qualified headless-Service names in this pod's namespace,
          # so the manifests work in any namespace.
          args:
            - coordinator
            - --port=50050
            - --metrics-port=9102
            - --renderers=dns:///paintbrush-renderer.$(POD_NAMESPACE).svc.cluster.local:50051
            - --stage1=dns:///paintbrush-stage1.$(POD_NAMESPACE).svc.cluster.local:50051
            - --stage2=dns:///paintbrush-stage2.$(POD_NAMESPACE).svc.cluster.local:50051
            - --data=/data
            - --max-running=$(COORDINATOR_MAX_RUNNING)
            - --connect-timeout-seconds=$(COORDINATOR_CONNECT_TIMEOUT_SECONDS)
            - --grace-seconds=30
          env:
            - name: POD_NAMESPACE
              valueFrom:
                fieldRef:
                  fieldPath: metadata.namespace
            - name: COORDINATOR_MAX_RUNNING
              valueFrom:
                configMapKeyRef:
                  name: paintbrush-settings
                  key: COORDINATOR_MAX_RUNNING
            - name: COORDINATOR_CONNECT_TIMEOUT_SECONDS
              valueFrom:
                configMapKeyRef:
                  name: paintbrush-settings
                  key: COORDINATOR_CONNECT_TIMEOUT_SECONDS
          ports:
            - name: grpc
              containerPort: 50050
              protocol: TCP
            - name: metrics
              containerPort: 9102
              protocol: TCP
          # It serves only once both scorer pools answered (each within
          # COORDINATOR_CONNECT_TIMEOUT_SECONDS, one after the other).
          startupProbe:
            grpc:
              port: 50050
            periodSeconds: 5
            failureThreshold: 60
          readinessProbe:
            grpc:
              port: 50050
            periodSeconds: 5
            failureThreshold: 2
          livenessProbe:
            grpc:
              port: 50050
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 6
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
            limits:
              cpu: "1"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /data
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: paintbrush-coordinator-data
        - name: tmp
          emptyDir:
            sizeLimit: 1Gi
---
apiVersion: v1
kind: Service
metadata:
  name: paintbrush-coordinator
  labels:
    app.kubernetes.io/name: paintbrush
    app.kubernetes.io/component: coordinator
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: paintbrush
    app.kubernetes.io/component: coordinator
  ports:
    # 50050: where `paintbrush submit|watch|edits|cancel` look by default.
    - name: grpc
      port: 50050
      targetPort: grpc
      appProtocol: grpc
    - name: metrics
      port: 9102
      targetPort: metrics
      appProtocol: http
---
# The job store and every edit's outputs and checkpoints (--data).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: paintbrush-coordinator-data
  labels:
    app.kubernetes.io/name: paintbrush
    app.kubernetes.io/component: coordinator
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 20Gi
