# App + worker sharing one data volume. SQLite by default; `--profile postgres` adds PostgreSQL
# (then set CLAB_DATABASE_URL=postgresql+psycopg://clab:clab@postgres:5432/clab for both).
# Publishing the port beyond loopback needs CLAB_API_TOKEN (the app refuses to start without).
x-settings: &settings
  CLAB_DATA_DIR: /data
  CLAB_DATABASE_URL: "${CLAB_DATABASE_URL:-}"
  CLAB_API_TOKEN: "${CLAB_API_TOKEN:?set CLAB_API_TOKEN, the container binds 0.0.0.0}"

services:
  app:
    build: .
    command: ["python", "-m", "app", "serve", "--workers", "0"]
    environment:
      <<: *settings
      CLAB_HOST: 0.0.0.0
      CLAB_PORT: "8000"
    ports:
      - "127.0.0.1:8000:8000"
    volumes:
      - clab-data:/data
  worker:
    build: .
    command: ["python", "-m", "worker", "run", "--migrate"]
    environment:
      <<: *settings
    volumes:
      - clab-data:/data
    depends_on:
      - app
  postgres:
    image: postgres:16
    profiles: ["postgres"]
    environment:
      POSTGRES_USER: clab
      POSTGRES_PASSWORD: clab
      POSTGRES_DB: clab
    volumes:
      - clab-pg:/var/lib/postgresql/data

volumes:
  clab-data:
  clab-pg:
