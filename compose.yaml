# Overture scaled out on one Docker host: API and workers as separate containers sharing a
# PostgreSQL job table, a Redis queue and a MinIO bucket (S3), and no folder: each container
# has its own scratch space. See "Scaling out" in README.md.
#
#   docker compose up --build -d
#   docker compose up -d --scale worker=4
#
# Every OVERTURE_* variable is a field of service/settings.py (tests/scale/test_deploy_files.py
# keeps this file, the Dockerfile and the code in step).
name: overture

x-overture-env: &overture-env
  OVERTURE_DATABASE_URL: postgresql+psycopg://overture:overture@postgres:5432/overture
  OVERTURE_QUEUE_URL: redis://redis:6379/0
  OVERTURE_DATA_DIR: /data
  # Inputs and outputs are objects in MinIO's bucket (created by minio-init); downloads are
  # redirected to presigned URLs, which name the endpoint as a browser on this host reaches it.
  OVERTURE_STORAGE_URL: s3://overture/jobs
  OVERTURE_S3_ENDPOINT_URL: http://minio:9000
  OVERTURE_S3_PUBLIC_ENDPOINT_URL: http://localhost:9000
  OVERTURE_SCRATCH_DIR: /data/scratch
  AWS_ACCESS_KEY_ID: overture
  AWS_SECRET_ACCESS_KEY: overture-secret
  AWS_REGION: us-east-1
  OVERTURE_LEASE_SECONDS: "20"
  OVERTURE_HEARTBEAT_SECONDS: "2"
  OVERTURE_MAX_ATTEMPTS: "3"

x-overture: &overture
  image: overture:latest
  build: .
  restart: unless-stopped

services:
  postgres:
    image: postgres:16
    environment:
      POSTGRES_USER: overture
      POSTGRES_PASSWORD: overture
      POSTGRES_DB: overture
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U overture -d overture"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  # S3-compatible object storage: every input, video, thumbnail and sprite. Port 9000 is
  # published so that the presigned URLs the API hands out work from this host's browser.
  minio:
    image: minio/minio
    command: ["server", "/data", "--console-address", ":9001"]
    environment:
      MINIO_ROOT_USER: overture
      MINIO_ROOT_PASSWORD: overture-secret
    ports:
      - "9000:9000"
    volumes:
      - objects:/data
    healthcheck:
      test: ["CMD", "mc", "ready", "local"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  # Creates the bucket once MinIO answers, then exits (safe to run again: --ignore-existing).
  minio-init:
    image: minio/mc
    entrypoint: ["/bin/sh", "-c"]
    command:
      - mc alias set store http://minio:9000 overture overture-secret && mc mb --ignore-existing store/overture
    restart: "no"
    depends_on:
      minio:
        condition: service_healthy

  redis:
    image: redis:7
    # The job table is the source of truth (the sweeper re-enqueues from it), so the queue
    # needs no persistence of its own.
    command: ["redis-server", "--save", "", "--appendonly", "no"]
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  # Runs the Alembic migrations once and exits; api and worker start after it, with
  # --no-migrate. (Leaving that flag out is also safe: service/migrate.py takes a PostgreSQL
  # advisory lock, so processes starting together migrate one at a time.)
  migrate:
    <<: *overture
    command: ["overture", "migrate"]
    restart: "no"
    environment:
      <<: *overture-env
    depends_on:
      postgres:
        condition: service_healthy

  api:
    <<: *overture
    command: ["overture", "api", "--host", "0.0.0.0", "--port", "8000", "--no-migrate"]
    environment:
      <<: *overture-env
    ports:
      - "8000:8000"
    healthcheck:
      test:
        - CMD
        - python
        - -c
        - "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4)"
      interval: 10s
      timeout: 5s
      start_period: 30s
      retries: 3
    depends_on:
      postgres:
        condition: service_healthy
      redis:
        condition: service_healthy
      minio-init:
        condition: service_completed_successfully
      migrate:
        condition: service_completed_successfully

  # Stateless: scale with `docker compose up -d --scale worker=N`. Each container runs
  # OVERTURE_WORKERS render processes; a container killed mid-job loses nothing (its lease
  # expires and another worker takes the job).
  worker:
    <<: *overture
    command: ["overture", "worker", "--no-migrate"]
    environment:
      <<: *overture-env
      OVERTURE_WORKERS: "2"
    stop_grace_period: 30s
    healthcheck:
      # A worker serves no HTTP: healthy means it reaches the job table, the queue and the bucket.
      test:
        - CMD
        - python
        - -c
        - "from service.settings import get_settings; from service.store import JobStore; from service.queue import JobQueue; from service.storage import open_storage; s = get_settings(); JobStore.from_url(s.resolved_database_url).ping(); JobQueue(s).ping(); open_storage(s).check()"
      interval: 15s
      timeout: 10s
      start_period: 30s
      retries: 3
    depends_on:
      postgres:
        condition: service_healthy
      redis:
        condition: service_healthy
      minio-init:
        condition: service_completed_successfully
      migrate:
        condition: service_completed_successfully

volumes:
  # MinIO's objects (inputs, videos, thumbnails); api and worker share nothing else on disk.
  objects:
  pgdata:
