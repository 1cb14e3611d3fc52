# The scale-out deployment: API replicas, N job workers, Redis (Dramatiq broker), PostgreSQL.
#   docker compose up -d --scale worker=4
# Configuration is environment variables only (MOCAP_*), the same names the CLI reads.
name: mocap

x-mocap-env: &mocap-env
  MOCAP_DATABASE_URL: postgresql+psycopg://mocap:mocap@postgres:5432/mocap
  MOCAP_BROKER_URL: redis://redis:6379/0
  MOCAP_DATA_DIR: /srv/mocap/data
  MOCAP_INDEX_DIR: /srv/mocap/library/index
  MOCAP_LOCAL_WORKER: "false"

services:
  api:
    build: .
    image: mocap-service:latest
    command: ["serve", "--host", "0.0.0.0", "--port", "8000"]
    environment:
      <<: *mocap-env
    ports:
      - "8000:8000"
    volumes:
      - data:/srv/mocap/data
      # Read-write: the API reloads the bundle when it changes, and its admin routes
      # (POST/DELETE /v1/clips) write it under the bundle's flock, like index-add jobs.
      - library:/srv/mocap/library
    depends_on:
      postgres:
        condition: service_healthy
      redis:
        condition: service_healthy
    restart: unless-stopped

  worker:
    image: mocap-service:latest
    command: ["worker"]
    environment:
      <<: *mocap-env
      MOCAP_WORKER_THREADS: "2"
      MOCAP_JOB_LEASE_S: "30"
    volumes:
      - data:/srv/mocap/data
      - library:/srv/mocap/library
    depends_on:
      api:
        condition: service_started
      postgres:
        condition: service_healthy
      redis:
        condition: service_healthy
    deploy:
      replicas: 2
    # No HTTP in a worker; the image's health check is the API's.
    healthcheck:
      disable: true
    stop_grace_period: 60s
    restart: unless-stopped

  redis:
    image: redis:7-alpine
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redis:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  postgres:
    image: postgres:16-alpine
    environment:
      POSTGRES_USER: mocap
      POSTGRES_PASSWORD: mocap
      POSTGRES_DB: mocap
    volumes:
      - postgres:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U mocap -d mocap"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

volumes:
  data:
  library:
  redis:
  postgres:
