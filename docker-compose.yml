# One image (Dockerfile) for every service; the command picks the role. docs/SCALE.md has the
# guide (one machine, or a study on N machines with one command per machine).
#
#   docker-compose up                     app + worker, SQLite in the data volume (as `make run`)
#   --profile postgres                    + PostgreSQL; set CLAB_DATABASE_URL=
#                                           postgresql+psycopg://clab:clab@postgres:5432/clab
#   --profile ray                         + a Ray head and a Ray worker (one GPU reserved); set
#                                           CLAB_RAY_ADDRESS=ray://host.docker.internal:10001
#
# The Ray nodes use the host's network (nodes on other machines must reach each other on Ray's
# ports); the worker is a Ray *client* of the head (port 10001), so it stays on the compose
# network next to the app and PostgreSQL. Every container that runs jobs or Ray tasks mounts the
# data dir at /data: on several machines CLAB_DATA_HOST_DIR must be the same shared filesystem
# (NFS, ...) on each of them. Publishing the app beyond loopback needs CLAB_API_TOKEN.
x-image: &image
  image: "${CLAB_IMAGE:-constraint-lab:latest}"
  build: .

x-data: &data
  volumes:
    - "${CLAB_DATA_HOST_DIR:-clab-data}:/data"

x-settings: &settings
  CLAB_DATA_DIR: /data
  CLAB_DATABASE_URL: "${CLAB_DATABASE_URL:-}"
  CLAB_API_TOKEN: "${CLAB_API_TOKEN:?set CLAB_API_TOKEN, the container binds 0.0.0.0}"
  CLAB_RAY_ADDRESS: "${CLAB_RAY_ADDRESS:-}"

services:
  app:
    <<: [*image, *data]
    command: ["python", "-m", "app", "serve", "--workers", "0"]
    environment:
      <<: *settings
      CLAB_HOST: 0.0.0.0
      CLAB_PORT: "8000"
    ports:
      - "127.0.0.1:8000:8000"
  worker:
    <<: [*image, *data]
    command: ["python", "-m", "worker", "run", "--migrate"]
    environment:
      <<: *settings
    extra_hosts:
      - "host.docker.internal:host-gateway"  # the Ray head's client port on this host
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
  ray-head:
    <<: [*image, *data]
    profiles: ["ray"]
    network_mode: host
    shm_size: "2gb"  # Ray's object store lives in /dev/shm
    command: ["ray", "start", "--head", "--block", "--port=6379",
              "--ray-client-server-port=10001", "--dashboard-host=127.0.0.1",
              "--num-cpus=${RAY_HEAD_CPUS:-1}"]
  ray-worker:
    <<: [*image, *data]
    profiles: ["ray"]
    network_mode: host
    shm_size: "2gb"
    command: ["ray", "start", "--block", "--address=${RAY_HEAD_ADDRESS:-127.0.0.1:6379}"]
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: 1
              capabilities: [gpu]

volumes:
  clab-data:
  clab-pg:
