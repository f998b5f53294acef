# Overture scaled out on one Docker host: API and workers as separate containers sharing a
# PostgreSQL job table, a Redis queue and one files volume. See "Scaling out" in README.md.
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
  OVERTURE_FILES_DIR: /data/files
  OVERTURE_LEASE_SECONDS: "20"
  OVERTURE_HEARTBEAT_SECONDS: "2"
  OVERTURE_MAX_ATTEMPTS: "3"

x-overture: &overture
  image: overture:latest
  build: .
  restart: unless-stopped
  volumes:
    - files:/data/files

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
      # A worker serves no HTTP: healthy means it reaches the job table and the queue.
      test:
        - CMD
        - python
        - -c
        - "from service.settings import get_settings; from service.store import JobStore; from service.queue import JobQueue; s = get_settings(); JobStore.from_url(s.resolved_database_url).ping(); JobQueue(s).ping()"
      interval: 15s
      timeout: 10s
      start_period: 30s
      retries: 3
    depends_on:
      postgres:
        condition: service_healthy
      redis:
        condition: service_healthy
      migrate:
        condition: service_completed_successfully

volumes:
  # Inputs, videos and thumbnails, shared by api and worker. On several hosts, back it with a
  # network file system (NFS, EFS, CephFS...) mounted at the same path.
  files:
  pgdata:
