# ExoRehab with PostgreSQL 15. Secrets come from the environment (or an .env file next to this one):
#   POSTGRES_PASSWORD=... EXO_SECRET_KEY=$(openssl rand -hex 32) docker compose up
# The app waits for the database's health check, migrates it to the head, seeds the demo login unless
# EXO_ENVIRONMENT=production (the default here), and serves on :8000 (scripts/start.sh).
services:
  db:
    image: postgres:15
    restart: unless-stopped
    environment:
      POSTGRES_USER: exo
      POSTGRES_DB: exo
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U exo -d exo"]
      interval: 2s
      timeout: 3s
      retries: 30
      start_period: 5s

  app:
    image: python:3.11-slim
    restart: unless-stopped
    depends_on:
      db:
        condition: service_healthy
    working_dir: /app
    volumes:
      - .:/app
    environment:
      EXO_ENVIRONMENT: ${EXO_ENVIRONMENT:-production}
      EXO_SECRET_KEY: ${EXO_SECRET_KEY:?set EXO_SECRET_KEY (32+ random characters)}
      EXO_DATABASE_URL: postgresql+psycopg://exo:${POSTGRES_PASSWORD}@db:5432/exo
      EXO_HOST: 0.0.0.0
      EXO_PORT: "8000"
      EXO_BIN: exo
      EXO_DB_WAIT_S: "120"
    # The image is plain Python: install the project, then the start-up sequence.
    command: ["bash", "-c", "pip install --no-cache-dir -q -e . && exec bash scripts/start.sh"]
    ports:
      - "8000:8000"
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 5
      start_period: 120s

volumes:
  pgdata:
