# fpca service behind a Zenoh router. From the repository root:
#   cp docker/fpca.env.example docker/fpca.env     # then put a token in it (see the file)
#   docker compose -f docker/compose.yaml up -d --build
# HTTP API on http://127.0.0.1:8000 (docs at /docs), Zenoh for robots at tcp/<this host>:7447.
# Two read-only mirror replicas as well:  docker compose -f docker/compose.yaml --profile mirror up -d
# (three replicas behind one router: robots reach whichever answers; see README "Replicas" and docs/RELIABILITY.md)
# Relative paths below are relative to this file's folder (docker/).
name: fpca

services:
  zenoh-router:
    # Keep the router's release in step with eclipse-zenoh in requirements.lock.
    image: eclipse/zenoh:1.10.2
    command: ["-c", "/etc/zenoh/router.json5"]
    volumes:
      - type: bind
        source: ./zenoh-router.json5
        target: /etc/zenoh/router.json5
        read_only: true
    ports:
      # The endpoint robots connect to. Published on every interface of the host by default; set
      # ZENOH_PUBLISH_ADDR to one address (e.g. the robot network's) or 127.0.0.1 to narrow it.
      - "${ZENOH_PUBLISH_ADDR:-0.0.0.0}:7447:7447/tcp"
    restart: unless-stopped
    init: true

  fpca:
    build: &fpca-build
      context: ..
      dockerfile: docker/Dockerfile
    image: fpca-kernels:latest
    # FPCA_TOKEN (required: the container binds 0.0.0.0). Copy fpca.env.example to fpca.env first.
    env_file: fpca.env
    environment:
      FPCA_ROLE: primary
      FPCA_ZENOH_MODE: client
      FPCA_ZENOH_CONNECT: tcp/zenoh-router:7447
      FPCA_ZENOH_LISTEN: ""   # a client does not listen: robots and replicas meet at the router
    ports:
      # HTTP on the host's loopback only; put a TLS reverse proxy in front to serve other machines.
      - "127.0.0.1:8000:8000"
    volumes:
      - fpca-home:/var/lib/fpca
      # The recordings root (server-side datasets), read-only. Compose stops with an error if it is missing.
      - &fpca-data
        type: bind
        source: ${FPCA_DATA_HOST:-../../shared/data}
        target: /data
        read_only: true
        bind:
          create_host_path: false
    depends_on:
      zenoh-router:
        condition: service_started
    healthcheck: &fpca-healthcheck
      # slim has no curl: the standard library asks /v1/health (no token needed).
      test: ["CMD", "python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:%s/v1/health' % os.environ.get('FPCA_PORT', '8000'), timeout=4)"]
      interval: 30s
      timeout: 5s
      start_period: 60s
      retries: 3
    # Also restarts it if the router was not up yet when it started (a Zenoh client gives up at once).
    restart: unless-stopped
    init: true

  # A second replica that answers plans and classifications, fetches versions from the primary by digest, and
  # answers builds with 409 naming the primary. Off unless started with `--profile mirror`.
  fpca-mirror: &fpca-mirror
    profiles: ["mirror"]
    build: *fpca-build   # the same image (a cached rebuild), so compose never tries to pull it
    image: fpca-kernels:latest
    env_file: fpca.env
    environment:
      FPCA_ROLE: mirror
      FPCA_PRIMARY: http://127.0.0.1:8000   # named in the 409 a build sent to a mirror gets
      FPCA_BUILD_DEFAULT: "false"   # version numbers and builds belong to the primary
      FPCA_ZENOH_MODE: client
      FPCA_ZENOH_CONNECT: tcp/zenoh-router:7447
      FPCA_ZENOH_LISTEN: ""
    ports:
      - "127.0.0.1:8001:8000"
    volumes:
      - fpca-mirror-home:/var/lib/fpca   # its own store: replicas never share one SQLite file
      - *fpca-data
    depends_on:
      zenoh-router:
        condition: service_started
      fpca:
        condition: service_healthy
    healthcheck: *fpca-healthcheck
    restart: unless-stopped
    init: true

  # A third replica: the same mirror with its own store and host port.
  fpca-mirror-2:
    <<: *fpca-mirror
    ports:
      - "127.0.0.1:8002:8000"
    volumes:
      - fpca-mirror-2-home:/var/lib/fpca
      - *fpca-data

volumes:
  fpca-home:
  fpca-mirror-home:
  fpca-mirror-2-home:
