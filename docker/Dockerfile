# The AUV2000 stack in one image: auv-sim, auv-controller, auv-ground and the rerun viewer.
# Build from the repository root:  docker build -f docker/Dockerfile -t auv-stack .
# Everything is installed at build time; nothing is fetched when a container runs.

FROM python:3.11-slim-bookworm AS build
WORKDIR /src
COPY pyproject.toml README.md LICENSE ./
# ground_tools/missions links to ../missions: the shipped missions are package data.
COPY missions ./missions
COPY auv_core ./auv_core
COPY vehicle_sim ./vehicle_sim
COPY controller_service ./controller_service
COPY ground_tools ./ground_tools
RUN python -m venv /opt/auv \
    && /opt/auv/bin/pip install --no-cache-dir --upgrade pip==24.3.1 \
    && /opt/auv/bin/pip install --no-cache-dir /src

FROM python:3.11-slim-bookworm
LABEL org.opencontainers.image.title="auv-stack" \
      org.opencontainers.image.description="AFtFoNTSMC controller stack and AUV2000 simulator over MAVLink"
# tini as PID 1: the kernel gives PID 1 no default signal actions, and the viewer's launcher
# (the `rerun` script) sets none for SIGTERM, so without an init every `docker stop` of the
# viewer waited out the grace period and ended in SIGKILL. tini passes the signal on, and reaps.
RUN apt-get update \
    && apt-get install -y --no-install-recommends tini=0.19.0-1+b3 \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --create-home --uid 10001 --shell /usr/sbin/nologin auv \
    && mkdir -p /data /config \
    && chown auv:auv /data
COPY --from=build /opt/auv /opt/auv
COPY missions /opt/auv/missions
COPY docker/config /config
# numba keeps its compiled kernels beside the sources by default: not writable here.
ENV PATH=/opt/auv/bin:$PATH \
    NUMBA_CACHE_DIR=/tmp/numba-cache \
    PYTHONUNBUFFERED=1 \
    HOME=/home/auv
USER 10001:10001
# rerun's opt-out of its usage analytics, for this user (rerun-sdk's documented switch): a fresh
# container otherwise prints the analytics banner on the viewer's first start.
RUN rerun analytics disable > /dev/null
WORKDIR /data
VOLUME ["/data"]
# The controller's ground port (UDP), the simulator's vehicle port (UDP), and the viewer's web
# page (9090) and gRPC server (9876) that the controller streams to.
EXPOSE 14550/udp 14560/udp 9090/tcp 9876/tcp
# Alive means: it answers a ground station's HEARTBEAT with its own (compose sets the port
# for each service; this default asks the controller).
HEALTHCHECK --interval=30s --timeout=10s --start-period=60s --retries=3 \
    CMD ["auv-ground", "ping", "--connect", "127.0.0.1:14550", "--timeout", "5"]
ENTRYPOINT ["/usr/bin/tini", "--"]
CMD ["auv-ground", "--help"]
