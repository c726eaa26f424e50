# A clinic that outgrows one box: API + workers on PostgreSQL and Redis.
# Set EXOTUNE_SECRET_KEY and POSTGRES_PASSWORD in an .env file beside this one.
name: exotune

x-exotune-env: &exotune-env
  EXOTUNE_ENV: ${EXOTUNE_ENV:-production}
  EXOTUNE_DATABASE_URL: postgresql+psycopg://exotune:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}@postgres:5432/exotune
  EXOTUNE_BROKER_URL: redis://redis:6379/0
  EXOTUNE_SECRET_KEY: ${EXOTUNE_SECRET_KEY:?set EXOTUNE_SECRET_KEY}
  EXOTUNE_COOKIE_SECURE: ${EXOTUNE_COOKIE_SECURE:-true}
  EXOTUNE_DATA_DIR: /data
  EXOTUNE_WORKERS: "0"

services:
  api:
    build: .
    image: exotune:latest
    command: ["exotune", "serve", "--host", "0.0.0.0", "--port", "8000"]
    environment: *exotune-env
    ports:
      - "127.0.0.1:8000:8000"
    volumes:
      - api-data:/data
    depends_on:
      postgres:
        condition: service_healthy
      redis:
        condition: service_healthy
    restart: unless-stopped

  worker:
    build: .
    image: exotune:latest
    command: ["exotune", "worker"]
    environment: *exotune-env
    volumes:
      - worker-data:/data
    depends_on:
      postgres:
        condition: service_healthy
      redis:
        condition: service_healthy
    restart: unless-stopped

  postgres:
    image: postgres:16
    environment:
      POSTGRES_USER: exotune
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}
      POSTGRES_DB: exotune
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U exotune -d exotune"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  redis:
    image: redis:7
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

volumes:
  api-data:
  worker-data:
  postgres-data:
  redis-data:
