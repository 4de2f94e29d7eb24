# The neuroplan service image: the package installed from this repository (not editable, the
# same dependencies as the README's commands), run as an unprivileged user, with the planner's
# Taichi kernels compiled into the offline cache at build time so a container is live in seconds.
#
#   docker build -f docker/Dockerfile -t neuroplan .          (from the repository root)
#   docker compose -f docker/compose.yaml up                  (router, service, scenario, viewer)
FROM python:3.11-slim

ENV PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONUNBUFFERED=1 \
    TI_SKIP_VERSION_CHECK=ON

RUN useradd --create-home --uid 1000 neuroplan

WORKDIR /src
COPY pyproject.toml setup.py README.md ./
COPY kernels ./kernels
COPY service ./service
COPY clients ./clients
RUN pip install --no-cache-dir . && rm -rf /src

USER neuroplan
WORKDIR /home/neuroplan
# Compile every kernel the service uses at the default 64^3 grid (~1-2 min once, here).
RUN python -c "from neuroplan.service.planning.planner import Planner; \
print(f'kernels compiled in {Planner(\"puma560\", cells=64).warm_up():.0f} s')"

# Standalone (docker run -p 7447:7447 neuroplan): a peer listening on every interface. The
# compose file switches to client mode connected to the router instead.
ENV NEUROPLAN_LISTEN=tcp/0.0.0.0:7447
EXPOSE 7447/tcp 9090/tcp 9876/tcp

# Healthy when the service's loop answers a `world` query (through NEUROPLAN_CONNECT, or the
# local listener).
HEALTHCHECK --interval=10s --timeout=10s --start-period=120s --retries=3 \
    CMD ["neuroplan", "--log-level", "ERROR", "world", "--timeout", "5"]

CMD ["neuroplan", "serve"]
