# The whole stack: the simulated AUV2000, the controller service and a rerun web viewer.
#   docker compose -f docker/compose.yaml up --build -d
#   docker compose -f docker/compose.yaml --profile ground run --rm ground     # upload a mission
# Real time by default. Published ports bind to 127.0.0.1 unless AUV_BIND says otherwise; every
# variable and its default is in docker/.env.example. Recordings, truth logs and the stored
# mission live in the named volume auv-data (/data in the containers).
name: auv-stack

x-image: &image
  image: auv-stack:${AUV_TAG:-latest}
  build:
    context: ..
    dockerfile: docker/Dockerfile
  environment:
    NUMBA_CACHE_DIR: /tmp/numba-cache
  volumes:
    - auv-data:/data
    - ./config:/config:ro

services:
  sim:
    <<: *image
    command:
      - auv-sim
      - --listen
      - 0.0.0.0:14560
      - --realtime
      - --scenario
      - ${AUV_SCENARIO:-2}
      - --initial-state
      - ${AUV_INITIAL_STATE:-0,0,2,0,0,0}
      - --duration
      - ${AUV_SIM_DURATION:-86400}
      - --seed
      - ${AUV_SEED:-1}
      - --control-rate
      - ${AUV_CONTROL_RATE:-100}
      - --truth-log
      - /data/truth.arrows
    healthcheck:
      test: ["CMD", "auv-ground", "ping", "--connect", "127.0.0.1:14560", "--timeout", "5"]
      interval: 30s
      timeout: 10s
      start_period: 60s
      retries: 3
    restart: unless-stopped
    stop_grace_period: 30s

  controller:
    <<: *image
    command:
      - auv-controller
      - --vehicle
      - sim:14560
      - --ground
      - 0.0.0.0:14550
      - --realtime
      - --control-rate
      - ${AUV_CONTROL_RATE:-100}
      - --method
      - ${AUV_METHOD:-aftfontsmc}
      - --sysid
      - ${AUV_SYSID:-1}
      - --home
      - ${AUV_HOME:-43.2,5.3,0}
      - --gains
      - /config/gains.toml
      - --save-gains
      - /data/gains.toml
      - --mission-store
      - /data/mission.waypoints
      - --rerun
      - connect:rerun+http://viewer:9876/proxy
      - --flight-log
      - /data/flight.arrows
    ports:
      - ${AUV_BIND:-127.0.0.1}:${AUV_GROUND_PORT:-14550}:14550/udp
    depends_on:
      sim:
        condition: service_started
      viewer:
        condition: service_started
    healthcheck:
      test: ["CMD", "auv-ground", "ping", "--connect", "127.0.0.1:14550", "--timeout", "5"]
      interval: 30s
      timeout: 10s
      start_period: 60s
      retries: 3
    restart: unless-stopped
    stop_grace_period: 30s

  viewer:
    <<: *image
    # rerun's web viewer (the page on 9090) and its gRPC server (9876) that the controller
    # streams to; inside the network it listens on every interface, outside only on AUV_BIND.
    command:
      - rerun
      - --serve-web
      - --bind
      - 0.0.0.0
      - --port
      - "9876"
      - --web-viewer-port
      - "9090"
    ports:
      - ${AUV_BIND:-127.0.0.1}:${AUV_WEB_PORT:-9090}:9090
      - ${AUV_BIND:-127.0.0.1}:${AUV_GRPC_PORT:-9876}:9876
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:9090', timeout=5)"]
      interval: 30s
      timeout: 10s
      start_period: 30s
      retries: 3
    restart: unless-stopped

  ground:
    <<: *image
    profiles: ["ground"]
    # One shot: upload the mission; then arm and start from the host (README, "Docker").
    command:
      - auv-ground
      - mission
      - upload
      - ${AUV_MISSION:-/opt/auv/missions/scenario2.toml}
      - --connect
      - controller:14550
    depends_on:
      controller:
        condition: service_healthy
    restart: "no"

volumes:
  auv-data:
