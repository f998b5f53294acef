# What every Overture pod reads: OVERTURE_* settings (service/settings.py) and the standard AWS
# variables of the bucket. Replace the example values (and keep the secret out of git).
apiVersion: v1
kind: ConfigMap
metadata:
  name: overture-config
  labels:
    app.kubernetes.io/name: overture
data:
  OVERTURE_QUEUE_URL: redis://redis:6379/0
  OVERTURE_DATA_DIR: /data
  # Inputs and outputs in a bucket: no volume is shared between pods.
  OVERTURE_STORAGE_URL: s3://overture/jobs
  OVERTURE_S3_ENDPOINT_URL: http://minio:9000
  OVERTURE_S3_PUBLIC_ENDPOINT_URL: https://objects.example.com
  OVERTURE_SCRATCH_DIR: /data/scratch
  OVERTURE_SIGNED_URL_SECONDS: "3600"
  OVERTURE_SHUTDOWN_SECONDS: "30"
  OVERTURE_LEASE_SECONDS: "20"
  OVERTURE_HEARTBEAT_SECONDS: "2"
  OVERTURE_MAX_ATTEMPTS: "3"
  OVERTURE_ALLOWED_HOSTS: "*"
  AWS_REGION: us-east-1
---
apiVersion: v1
kind: Secret
metadata:
  name: overture-secrets
  labels:
    app.kubernetes.io/name: overture
type: Opaque
stringData:
  OVERTURE_DATABASE_URL: postgresql+psycopg://overture:change-me@postgres:5432/overture
  AWS_ACCESS_KEY_ID: overture
  AWS_SECRET_ACCESS_KEY: change-me
---
# KEDA's PostgreSQL trigger reads the job table with a libpq connection string (no
# "+psycopg": that is SQLAlchemy's spelling), through the TriggerAuthentication in keda.yaml.
apiVersion: v1
kind: Secret
metadata:
  name: overture-keda
  labels:
    app.kubernetes.io/name: overture
type: Opaque
stringData:
  connection: postgresql://overture:change-me@postgres:5432/overture?sslmode=disable
