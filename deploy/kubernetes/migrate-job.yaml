# The job table's migrations, once per release: apply it and wait before rolling out api and
# workers (`kubectl wait --for=condition=complete job/overture-migrate`). Migrating is also
# safe from the pods themselves (an advisory lock lets one run at a time; at head it is a
# no-op), so a pod that starts first does not break.
apiVersion: batch/v1
kind: Job
metadata:
  name: overture-migrate
  labels:
    app.kubernetes.io/name: overture
    app.kubernetes.io/component: migrate
spec:
  backoffLimit: 4
  ttlSecondsAfterFinished: 3600
  template:
    metadata:
      labels:
        app.kubernetes.io/name: overture
        app.kubernetes.io/component: migrate
    spec:
      restartPolicy: OnFailure
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: migrate
          image: overture:latest
          command: ["overture", "migrate"]
          envFrom:
            - configMapRef:
                name: overture-config
            - secretRef:
                name: overture-secrets
          resources:
            requests:
              cpu: 100m
              memory: 128Mi
            limits:
              memory: 256Mi
