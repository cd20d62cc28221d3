# A vgai swarm in containers: a Zenoh router with access control, the world (physics + radio),
# the MCAP recorder and N agent replicas, all on one Compose network; the recording lands in
# ./recordings/<run>/.
# Compose v2 (`docker compose`). The run ends by itself with the world's exit status:
#
#   docker compose up --build --exit-code-from world       # N = 8, shipped VGAI (vis-dagnn-disk-f12), 100 steps
#   VGAI_N=16 VGAI_RUN=big docker compose up --exit-code-from world      # replicas follow VGAI_N
#   VGAI_CONTROLLER=local docker compose up --exit-code-from world       # the position-based baseline
#   VGAI_CONTROLLER=vis-grnn VGAI_CHECKPOINT=<name|path> docker compose up --exit-code-from world
#   vgai viz recordings/compose/run.mcap --out run.rrd --png run.png     # on the host ([viz])
#   VGAI_STEPS=3000 docker compose --profile viz up --build --exit-code-from world   # live view:
#   rerun rerun+http://127.0.0.1:9877/proxy           # ... on the host, while the run goes
#   (Foxglove: open ws://127.0.0.1:8765, the same viewer serves it too)
#
# Knobs (environment or .env): VGAI_N, VGAI_STEPS, VGAI_SEED, VGAI_RUN; VGAI_CONTROLLER and
# VGAI_CHECKPOINT (a shipped checkpoint's name, found in ./checkpoints mounted at /checkpoints or
# the image's /app/checkpoints, or a path inside the container); VGAI_WAIT (seconds the world
# waits for the next agent) and VGAI_START_WAIT (for the first); VGAI_UID / VGAI_GID (who owns
# the recordings: your `id -u` / `id -g`); VGAI_AGENT_UID (the agents' user, default 1001);
# build: BASE_IMAGE, PIP_INDEX_URL, TORCH_INDEX (see the
# Dockerfile) and ZENOH_IMAGE (the router's image), for building behind a mirror; VGAI_VIZ_PORT
# (the live viewer's port on the host, default 9877) and VGAI_FOXGLOVE_PORT (its Foxglove
# WebSocket port, default 8765).
#
# Live view (the `viz` profile): a `viewer` service, `vgai viz --live` in an image with the [viz]
# and [foxglove] extras (vgai-viz, EXTRAS=viz,foxglove), subscribes to the run like the recorder
# (with the recorder's observer credentials: it may watch everything and put nothing) and serves
# it to Rerun viewers over gRPC on port 9877 and to Foxglove over WebSocket on 8765; the world
# waits for it to be subscribed (healthy) when the profile is on, so it shows every step, and
# it keeps serving after the run until compose stops it.
# Without the profile the service and its image do not exist.
#
# How the run ends: --exit-code-from world stops every container as soon as the first one exits
# and returns the world's status, so the world must be the first to exit. It is: after the end
# message the world waits for the agents to leave and for the recorder to finish its file and
# drop its liveliness token (--wait-recorder true), then writes its files and exits; agents and
# recorder, their work done, stay up (--exit-delay) until compose stops them, and exit 0 (the
# recorder: 1 if messages are missing). A world that fails (e.g. exit 3, agents missing) ends
# the run the same way, with its status and its error in the log.
#
# Agent ids: the replicas are identical; each agent runs `vgai agent --id auto`, which claims an
# id 0..N-1 from the world's allocator (a Zenoh queryable on vgai/@v1/<run>/world/ids, see
# vgai_world/runtime/id_claim.py): one process hands them out, so no two agents share one, and
# an agent that restarts gets a free id back. The world starts once the recorder is subscribed
# (its healthcheck waits for the ready file `vgai record --ready-file` writes) and waits for all
# N agents and the recorder (Zenoh liveliness) before step 0.
# init: true forwards Ctrl-C / SIGTERM to vgai, and the grace period lets the recorder finish
# its MCAP file before Docker kills anything.
#
# Access control (docs/RUNTIME.md, "Trust model"): the `credentials` service runs
# `vgai secure init` as root into the named volume `credentials` (new passwords every `up`) and
# is healthy once they are written; the router (zenohd -c router/zenoh.json5) starts then,
# authenticates every client and applies the run's rules: the world may use every key of the
# run, the recorder may watch everything and put nothing, agents may put only actions and outboxes and hear only observations, inboxes
# and the world's end, and a client without credentials is refused. The replicas are identical
# and claim their ids, so they share one `agents` user that may act for any agent id: one agent
# container can still forge another agent's action (vgai swarm gives every host its own user).
# Each container mounts the volume read-only and is passed only its own file; the router's
# password dictionary is root's, the world's and recorder's files belong to VGAI_UID and the
# agents' to VGAI_AGENT_UID (a different user: an agent container cannot read the world's
# credentials). Compose's per-service `secrets:` would need the files on the host before `up`,
# and volume `subpath` mounts are checked when containers are created, before the init ran.
# The credentials service stays up (--stay) until compose stops it, and exits 0 then: a one-shot
# service that exits, even successfully, would end the run at once under --exit-code-from world
# (which implies --abort-on-container-exit, any container's exit).
name: vgai

# The controller of every run unless VGAI_CONTROLLER / VGAI_CHECKPOINT say otherwise: the shipped
# vision controller with the best validation cost (CNN + DAGNN from the camera strips the world
# renders; `vgai swarm`'s default, swarm_cmd.DEFAULT_CONTROLLER).
x-controller: {controller: &controller "${VGAI_CONTROLLER:-vis-dagnn-disk-f12}", checkpoint: &checkpoint "${VGAI_CHECKPOINT:-}"}

x-credentials: &credentials {type: volume, source: credentials, target: /run/vgai-secrets,
                              read_only: true}

x-vgai: &vgai
  image: vgai:latest
  build:
    context: .
    args:  # taken from the environment when set, else the Dockerfile's defaults
      - BASE_IMAGE
      - PIP_INDEX_URL
      - TORCH_INDEX
  init: true
  stop_grace_period: 30s
  user: "${VGAI_UID:-1000}:${VGAI_GID:-1000}"
  volumes:
    - ./recordings:/app/recordings
    - ./checkpoints:/checkpoints:ro
  environment:
    OMP_NUM_THREADS: "1"
  depends_on:
    router:
      condition: service_started

volumes:
  credentials: {}

services:
  credentials:
    <<: *vgai
    user: "0:0"
    command: ["vgai", "secure", "init", "--run", "${VGAI_RUN:-compose}", "--claim-ids",
              "--out", "/run/vgai-secrets", "--router-path", "/run/vgai-secrets/router",
              "--owner", "${VGAI_UID:-1000}:${VGAI_GID:-1000}",
              "--agents-owner", "${VGAI_AGENT_UID:-1001}:${VGAI_GID:-1000}",
              "--ready-file", "/tmp/vgai-credentials.ready", "--stay"]
    volumes:
      - credentials:/run/vgai-secrets
    depends_on: []
    restart: "no"
    healthcheck:
      test: ["CMD", "test", "-f", "/tmp/vgai-credentials.ready"]
      interval: 1s
      timeout: 1s
      retries: 60
      start_period: 300s

  router:
    image: ${ZENOH_IMAGE:-eclipse/zenoh:1.10.2}
    init: true
    stop_grace_period: 10s
    command: ["-c", "/run/vgai-secrets/router/zenoh.json5",
              "--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting"]
    volumes:
      - *credentials
    ports:
      - "7447:7447"
    depends_on:
      credentials:
        condition: service_healthy

  recorder:
    <<: *vgai
    command: ["vgai", "record", "--run", "${VGAI_RUN:-compose}",
              "--connect", "tcp/router:7447",
              "--credentials", "/run/vgai-secrets/recorder/credentials",
              "--connect-timeout", "60",
              "--config", '{"n": ${VGAI_N:-8}, "steps": ${VGAI_STEPS:-100}, "seed": ${VGAI_SEED:-0}}',
              "--out", "recordings/${VGAI_RUN:-compose}/run.mcap",
              "--ready-file", "/tmp/vgai-recorder.ready", "--exit-delay", "120"]
    volumes: &volumes
      - ./recordings:/app/recordings
      - ./checkpoints:/checkpoints:ro
      - *credentials
    healthcheck:
      test: ["CMD", "test", "-f", "/tmp/vgai-recorder.ready"]
      interval: 1s
      timeout: 1s
      retries: 60
      start_period: 300s

  world:
    <<: *vgai
    command: ["vgai", "world", "--run", "${VGAI_RUN:-compose}",
              "--connect", "tcp/router:7447",
              "--credentials", "/run/vgai-secrets/world/credentials",
              "--connect-timeout", "60",
              "--n", "${VGAI_N:-8}", "--steps", "${VGAI_STEPS:-100}", "--seed", "${VGAI_SEED:-0}",
              "--controller", *controller, "--checkpoint", *checkpoint,
              "--wait-recorder", "true",
              "--wait-timeout", "${VGAI_WAIT:-120}", "--start-timeout", "${VGAI_START_WAIT:-600}",
              "--out", "recordings/${VGAI_RUN:-compose}/world"]
    volumes: *volumes
    depends_on:
      router:
        condition: service_started
      recorder:
        condition: service_healthy
      viewer:  # only with --profile viz
        condition: service_healthy
        required: false

  agent:
    <<: *vgai
    user: "${VGAI_AGENT_UID:-1001}:${VGAI_GID:-1000}"
    command: ["vgai", "agent", "--run", "${VGAI_RUN:-compose}", "--id", "auto",
              "--connect", "tcp/router:7447",
              "--credentials", "/run/vgai-secrets/agents/credentials",
              "--connect-timeout", "60",
              "--n", "${VGAI_N:-8}", "--steps", "${VGAI_STEPS:-100}", "--seed", "${VGAI_SEED:-0}",
              "--controller", *controller, "--checkpoint", *checkpoint,
              "--world-timeout", "${VGAI_START_WAIT:-600}", "--exit-delay", "120"]
    volumes: *volumes
    deploy:
      replicas: ${VGAI_N:-8}
    depends_on:
      router:
        condition: service_started
      world:
        condition: service_started

  viewer:
    <<: *vgai
    image: vgai-viz:latest
    build:
      context: .
      args: [BASE_IMAGE, PIP_INDEX_URL, TORCH_INDEX, "EXTRAS=viz,foxglove"]
    profiles: [viz]
    command: ["vgai", "viz", "--live", "--run", "${VGAI_RUN:-compose}",
              "--connect", "tcp/router:7447",
              "--credentials", "/run/vgai-secrets/recorder/credentials",
              "--serve", "9877", "--foxglove", "8765", "--bind", "0.0.0.0",
              "--ready-file", "/tmp/vgai-viewer.ready", "--exit-delay", "3600"]
    volumes: *volumes
    ports:
      - "${VGAI_VIZ_PORT:-9877}:9877"
      - "${VGAI_FOXGLOVE_PORT:-8765}:8765"
    healthcheck:
      test: ["CMD", "test", "-f", "/tmp/vgai-viewer.ready"]
      interval: 1s
      timeout: 1s
      retries: 60
      start_period: 300s
