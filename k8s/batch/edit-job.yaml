apiVersion: batch/v1
kind: Job
metadata:
  name: paintbrush-batch
  labels:
    app.kubernetes.io/name: paintbrush
    app.kubernetes.io/component: batch-edit
spec:
  completionMode: Indexed
  # One index per edits/edit-<i>.json.
  completions: 3
  parallelism: 2
  # Each index retries on its own; a retry resumes from the index's last checkpoint.
  backoffLimitPerIndex: 2
  podFailurePolicy:
    rules:
      # Exit 2 is a bad config or flag: retrying cannot fix it.
      - action: FailIndex
        onExitCodes:
          containerName: edit
          operator: In
          values: [2]
  ttlSecondsAfterFinished: 604800
  template:
    metadata:
      labels:
        app.kubernetes.io/name: paintbrush
        app.kubernetes.io/component: batch-edit
    spec:
      restartPolicy: Never
      serviceAccountName: paintbrush-batch
      automountServiceAccountToken: false
      enableServiceLinks: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: edit
          image: paintbrush
          imagePullPolicy: IfNotPresent
          # tini forwards SIGTERM to the edit; the shell only picks this index's files. A resumed
          # run keeps the config (threads included) stored in its checkpoint.
          command: ["/usr/bin/tini", "--", "/bin/sh", "-c"]
          args:
            - |
              set -eu
              out="/output/edit-${JOB_COMPLETION_INDEX}"
              if [ -f "${out}/checkpoint/state.json" ]; then
                exec paintbrush edit --resume "${out}" \
                  --stage1 "${STAGE1}" --stage2 "${STAGE2}" --quiet
              fi
              exec paintbrush edit --preset "${EDIT_PRESET}" \
                --config "/edits/edit-${JOB_COMPLETION_INDEX}.json" --out "${out}" \
                --scorer grpc --stage1 "${STAGE1}" --stage2 "${STAGE2}" \
                --threads "${EDIT_THREADS}" --quiet
          env:
            - name: POD_NAMESPACE
              valueFrom:
                fieldRef:
                  fieldPath: metadata.namespace
            - name: STAGE1
              value: dns:///paintbrush-stage1.$(POD_NAMESPACE).svc.cluster.local:50051
            - name: STAGE2
              value: dns:///paintbrush-stage2.$(POD_NAMESPACE).svc.cluster.local:50051
            # The edits' files override this preset; "paper" for the authors' settings.
            - name: EDIT_PRESET
              value: fast
            # LibTorch would otherwise start a thread per node core, not per CPU of the limit.
            - name: EDIT_THREADS
              valueFrom:
                resourceFieldRef:
                  containerName: edit
                  resource: limits.cpu
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
            limits:
              cpu: "2"
              memory: 4Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: edits
              mountPath: /edits
              readOnly: true
            - name: output
              mountPath: /output
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: edits
          configMap:
            name: paintbrush-batch-edits
        - name: output
          persistentVolumeClaim:
            claimName: paintbrush-batch-output
        - name: tmp
          emptyDir:
            sizeLimit: 1Gi
