# A vgai swarm in containers: a Zenoh router, the world (physics + radio), the MCAP recorder and
# N agent replicas, all on one Compose network; the recording lands in ./recordings/<run>/.
#
#   docker compose up --build                       # N = 8, local controller, 100 steps
#   VGAI_N=16 VGAI_RUN=big docker compose up        # replicas follow VGAI_N
#   vgai viz recordings/compose/run.mcap --out run.rrd --png run.png
#
# Agent ids: the replicas are identical; each agent runs `vgai agent --id auto`, which claims an
# id 0..N-1 from the world's allocator (a Zenoh queryable on vgai/@v1/<run>/world/ids, see
# vgai_world/runtime/id_claim.py): one process hands them out, so no two agents share one, and
# an agent that restarts gets a free id back. The world starts once the recorder is subscribed (its
# healthcheck waits for the ready file `vgai record --ready-file` writes) and waits for all N
# agents and the recorder (Zenoh liveliness, --wait-recorder) before step 0.
# init: true forwards Ctrl-C / SIGTERM to vgai, and the grace period lets the recorder finish
# its MCAP file before Docker kills anything.
name: vgai

x-vgai: &vgai
  image: vgai:latest
  build: .
  init: true
  stop_grace_period: 30s
  volumes:
    - ./recordings:/app/recordings
  environment:
    OMP_NUM_THREADS: "1"
  depends_on:
    - router

services:
  router:
    image: eclipse/zenoh:1.10.2
    init: true
    stop_grace_period: 10s
    command: ["--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting"]
    ports:
      - "7447:7447"

  recorder:
    <<: *vgai
    command: ["vgai", "record", "--run", "${VGAI_RUN:-compose}",
              "--connect", "tcp/router:7447",
              "--config", '{"n": ${VGAI_N:-8}, "steps": ${VGAI_STEPS:-100}, "seed": ${VGAI_SEED:-0}}',
              "--out", "recordings/${VGAI_RUN:-compose}/run.mcap",
              "--ready-file", "/tmp/vgai-recorder.ready"]
    healthcheck:
      test: ["CMD", "test", "-f", "/tmp/vgai-recorder.ready"]
      interval: 1s
      timeout: 1s
      retries: 60
      start_period: 60s

  world:
    <<: *vgai
    command: ["vgai", "world", "--run", "${VGAI_RUN:-compose}",
              "--connect", "tcp/router:7447",
              "--n", "${VGAI_N:-8}", "--steps", "${VGAI_STEPS:-100}", "--seed", "${VGAI_SEED:-0}",
              "--controller", "${VGAI_CONTROLLER:-local}", "--wait-recorder", "true",
              "--out", "recordings/${VGAI_RUN:-compose}/world"]
    depends_on:
      router:
        condition: service_started
      recorder:
        condition: service_healthy

  agent:
    <<: *vgai
    command: ["vgai", "agent", "--run", "${VGAI_RUN:-compose}", "--id", "auto",
              "--connect", "tcp/router:7447",
              "--n", "${VGAI_N:-8}", "--steps", "${VGAI_STEPS:-100}", "--seed", "${VGAI_SEED:-0}",
              "--controller", "${VGAI_CONTROLLER:-local}"]
    deploy:
      replicas: ${VGAI_N:-8}
    depends_on:
      - router
      - world
