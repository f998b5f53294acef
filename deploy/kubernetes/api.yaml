# The HTTP API: stateless, any number of replicas behind the Service. Ready (and sent traffic)
# only while /readyz finds the job table, the queue and the bucket; restarted when /healthz
# stops answering. Each pod's scratch folder (uploads being checked) is its own emptyDir.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: overture-api
  labels:
    app.kubernetes.io/name: overture
    app.kubernetes.io/component: api
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: overture
      app.kubernetes.io/component: api
  template:
    metadata:
      labels:
        app.kubernetes.io/name: overture
        app.kubernetes.io/component: api
    spec:
      # SIGTERM: uvicorn stops within OVERTURE_SHUTDOWN_SECONDS (30); the rest is margin.
      terminationGracePeriodSeconds: 40
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: api
          image: overture:latest
          command: ["overture", "api", "--host", "0.0.0.0", "--port", "8000"]
          ports:
            - name: http
              containerPort: 8000
          envFrom:
            - configMapRef:
                name: overture-config
            - secretRef:
                name: overture-secrets
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
            timeoutSeconds: 4
            failureThreshold: 3
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            initialDelaySeconds: 10
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          volumeMounts:
            - name: scratch
              mountPath: /data/scratch
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
            limits:
              memory: 1Gi
      volumes:
        - name: scratch
          emptyDir:
            sizeLimit: 4Gi
---
apiVersion: v1
kind: Service
metadata:
  name: overture-api
  labels:
    app.kubernetes.io/name: overture
    app.kubernetes.io/component: api
spec:
  selector:
    app.kubernetes.io/name: overture
    app.kubernetes.io/component: api
  ports:
    - name: http
      port: 80
      targetPort: http
