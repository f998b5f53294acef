# The render workers: stateless, scaled by KEDA on the job table (keda.yaml). Each pod runs
# OVERTURE_WORKERS render processes and its sweeper; a pod lost mid-job loses nothing (the
# lease expires, another worker redoes the job). On SIGTERM every process is gone within
# OVERTURE_SHUTDOWN_SECONDS and the jobs it was rendering are queued again at once, so the
# grace period is that plus a margin: Kubernetes never has to SIGKILL a render.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: overture-worker
  labels:
    app.kubernetes.io/name: overture
    app.kubernetes.io/component: worker
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: overture
      app.kubernetes.io/component: worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: overture
        app.kubernetes.io/component: worker
    spec:
      terminationGracePeriodSeconds: 40
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: worker
          image: overture:latest
          command: ["overture", "worker"]
          envFrom:
            - configMapRef:
                name: overture-config
            - secretRef:
                name: overture-secrets
          env:
            - name: OVERTURE_WORKERS
              value: "2"
            # Two render processes of at most 2 GiB of address space each (README, "Bounds").
            - name: OVERTURE_WORKER_MEMORY_BYTES
              value: "2147483648"
          volumeMounts:
            - name: scratch
              mountPath: /data/scratch
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
            limits:
              memory: 4Gi
      volumes:
        - name: scratch
          emptyDir:
            sizeLimit: 8Gi
