# Workers on queue depth, read from the job table (the truth; no Redis needed): KEDA's
# PostgreSQL trigger runs the query every pollingInterval and keeps
# ceil(result / targetQueryValue) worker pods, so one pod per OVERTURE_WORKERS (2) jobs.
# The query counts the queued jobs and those being rendered: counting only queued ones would
# scale in while pods are mid-render (each scale-in sends SIGTERM to a busy pod, whose jobs go
# back to the queue). minReplicaCount 0: no job, no worker pod; the first queued job brings
# one up within pollingInterval.
apiVersion: keda.sh/v1alpha1
kind: ScaledObject
metadata:
  name: overture-worker
  labels:
    app.kubernetes.io/name: overture
    app.kubernetes.io/component: worker
spec:
  scaleTargetRef:
    name: overture-worker
  minReplicaCount: 0
  maxReplicaCount: 20
  pollingInterval: 10
  cooldownPeriod: 120
  triggers:
    - type: postgresql
      authenticationRef:
        name: overture-keda
      metadata:
        query: "SELECT count(*) FROM jobs WHERE status IN ('queued', 'running')"
        targetQueryValue: "2"
        activationTargetQueryValue: "0"
---
apiVersion: keda.sh/v1alpha1
kind: TriggerAuthentication
metadata:
  name: overture-keda
  labels:
    app.kubernetes.io/name: overture
spec:
  secretTargetRef:
    - parameter: connection
      name: overture-keda
      key: connection
