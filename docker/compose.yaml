# grasp-planner REST service for a lab machine (Compose specification; no `version:` key).
#
#   docker compose -f docker/compose.yaml up -d --build
#   curl -fsS http://127.0.0.1:8000/readyz          # or open http://127.0.0.1:8000/docs
#   docker compose -f docker/compose.yaml down
#
# Paths below are relative to this file: the build context is the repository root.
# The health check is the image's own (HEALTHCHECK in docker/Dockerfile, GET /healthz).
name: grasp-planner

services:
  grasp-planner:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: grasp-planner:0.1.0
    ports:
      - "8000:8000"
    restart: unless-stopped
    # tini as PID 1: forwards SIGTERM to the server and reaps exited planning workers
    init: true
    # Immutable root; the service writes only to /tmp, a size-bounded tmpfs, and to the mesh
    # store's volume.
    read_only: true
    tmpfs:
      - /tmp:size=256m,mode=1777
    # The durable mesh store (GRASP_STORE_DIR below): uploaded meshes survive restarts and
    # redeploys; `docker compose down -v` deletes them.
    volumes:
      - grasp-meshes:/var/lib/grasp-planner
    cap_drop:
      - ALL
    security_opt:
      - no-new-privileges:true
    environment:
      # Settings of service/settings.py (prefix GRASP_). The image listens on GRASP_HOST=0.0.0.0,
      # GRASP_PORT=8000; change the published port above rather than GRASP_PORT.
      GRASP_POOL_SIZE: "2"
      GRASP_QUEUE_SIZE: "16"
      GRASP_DEADLINE_S: "30"
      GRASP_MAX_BODY_BYTES: "67108864"
      GRASP_MAX_MESH_FACES: "500000"
      GRASP_CACHE_BYTES: "268435456"
      # address space per planning worker (virtual, not resident): a plan on a 100,000-face
      # mesh with 20,000 candidates peaks at about 800 MiB of it, 170 MiB of which is numba's
      # LLVM mapped in (resident: about 320 MB per worker, so two fit the 2 GiB limit); a hostile
      # file that needs more fails alone with 413 instead of getting the container OOM-killed
      GRASP_WORKER_MEMORY_BYTES: "1073741824"
      # the mesh store, in the volume above, bounded (least recently used meshes evicted)
      GRASP_STORE_DIR: "/var/lib/grasp-planner/meshes"
      GRASP_STORE_BYTES: "4294967296"
      # The names clients may use in the Host header (service/http/guard.py: a DNS-rebinding page
      # is refused with 421). The container listens on 0.0.0.0, which is no name: add the
      # machine's name and address as the lab's clients type them, e.g.
      # "localhost,127.0.0.1,::1,lab-pc,lab-pc.example.org,192.168.1.20". The health checks
      # (/healthz, /readyz) answer whatever the Host.
      GRASP_ALLOWED_HOSTS: "localhost,127.0.0.1,::1"
      # Slow clients: a request's headers must arrive within 10 s, its body within 60 s
      # (408 and the connection closed); a reverse proxy in front (nginx, Caddy) may enforce
      # its own and then list itself here to pass on the clients' addresses:
      # GRASP_TRUSTED_PROXIES: "10.88.0.1"
      GRASP_HEADER_TIMEOUT_S: "10"
      GRASP_BODY_TIMEOUT_S: "60"
      # Who may call (docs/service/access.md): uncomment for bearer tokens from a file that is
      # mounted read-only as a secret (one "TOKEN [ro|rw] [NAME]" per line), pages of other
      # origins, and the per-client cap.
      # GRASP_API_TOKENS: /run/secrets/grasp_tokens
      # GRASP_CORS_ORIGINS: "http://lab-pc:8888"
      # GRASP_CLIENT_CONCURRENCY: "4"
    # secrets:
    #   - grasp_tokens
    deploy:
      resources:
        limits:
          cpus: "2"
          memory: 2g
    # SIGTERM drains: /readyz turns 503, in-flight requests get GRASP_DEADLINE_S + 5 s to finish
    stop_grace_period: 40s

volumes:
  grasp-meshes: {}
# secrets:
#   grasp_tokens:
#     file: ./tokens   # the image's user reads it: chown 10001 tokens && chmod 600 tokens
