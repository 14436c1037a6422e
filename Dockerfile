# One image for the app and the worker (docker-compose.yml picks the command).
FROM python:3.11-slim
WORKDIR /srv
RUN apt-get update && apt-get install -y --no-install-recommends build-essential && rm -rf /var/lib/apt/lists/*
COPY pyproject.toml README.md ./
COPY control control
COPY app app
COPY worker worker
COPY frontend frontend
COPY migrations migrations
RUN pip install --no-cache-dir torch==2.13.0 \
 && pip install --no-cache-dir -e .
ENV CLAB_DATA_DIR=/data
EXPOSE 8000
CMD ["python", "-m", "app", "serve", "--workers", "0"]
