# feedopt on many machines, as one Compose project: PostgreSQL holds the
# studies, the service serves the API and dashboard without local workers,
# and N stateless workers claim trials (scale them: --scale worker=8, or
# run `feedopt work --db postgres://...` on other machines).
#
#   docker compose -f deploy/compose.yaml up --build --scale worker=3
#   curl -s -X POST -H 'Content-Type: application/json' \
#        --data @api/examples/grade-study.json http://127.0.0.1:8080/v1/studies
#
# The password comes from PGPASSWORD, never from the URL, so it shows in no
# process list or log. Change it (or use a secret) outside a test setup.
name: feedopt

x-feedopt-env: &feedopt-env
  PGPASSWORD: ${FEEDOPT_DB_PASSWORD:-feedopt}
  RUST_LOG: info

services:
  db:
    image: postgres:15
    environment:
      POSTGRES_USER: feedopt
      POSTGRES_PASSWORD: ${FEEDOPT_DB_PASSWORD:-feedopt}
      POSTGRES_DB: feedopt
    volumes:
      - studies:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U feedopt -d feedopt"]
      interval: 2s
      timeout: 3s
      retries: 30

  api:
    build: ..
    command: ["serve", "--bind", "0.0.0.0:8080", "--no-local-workers",
              "--db", "postgres://feedopt@db:5432/feedopt"]
    environment: *feedopt-env
    ports:
      - "127.0.0.1:8080:8080"
    depends_on:
      db:
        condition: service_healthy

  worker:
    build: ..
    # Workers are stateless: kill, restart or add them at any time. A
    # killed worker's trials go back to the queue (heartbeat older than
    # 30 s), at most 3 claims per trial.
    command: ["work", "--db", "postgres://feedopt@db:5432/feedopt"]
    environment: *feedopt-env
    stop_signal: SIGTERM
    stop_grace_period: 60s
    deploy:
      replicas: 3
    depends_on:
      db:
        condition: service_healthy

volumes:
  studies:
