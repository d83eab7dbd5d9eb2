# A batch of edits as one Indexed Job: index i runs `paintbrush edit` on edits/edit-<i>.json
# against the scorer pools of a running overlay, in the same namespace, writing to a volume.
# Add an edit: drop edit-<n>.json into edits/, list it below and raise the Job's completions.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: paintbrush
labels:
  - pairs:
      app.kubernetes.io/part-of: paintbrush
    includeTemplates: true
resources:
  - service-account.yaml
  - output-volume.yaml
  - edit-job.yaml
configMapGenerator:
  - name: paintbrush-batch-edits
    files:
      - edits/edit-0.json
      - edits/edit-1.json
      - edits/edit-2.json
images:
  - name: paintbrush
    newTag: 0.1.0
