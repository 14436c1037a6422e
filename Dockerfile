# One image for the app, the worker and the Ray head/worker nodes (docker-compose.yml picks the
# command). PyPI's Linux torch wheel is the CUDA build (docs/pitfalls.md), so the same image
# trains on a GPU Ray node (the container needs the NVIDIA runtime there).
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
 && pip install --no-cache-dir -e '.[postgres,ray]'
ENV CLAB_DATA_DIR=/data
EXPOSE 8000
CMD ["python", "-m", "app", "serve", "--workers", "0"]
