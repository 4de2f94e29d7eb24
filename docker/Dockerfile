# The neuroplan service image: the package installed from this repository (not editable, the
# same dependencies as the README's commands), run as an unprivileged user, with the planner's
# Taichi kernels compiled into the offline cache at build time so a container is live in seconds.
#
#   docker build -f docker/Dockerfile -t neuroplan .          (from the repository root)
#   docker compose -f docker/compose.yaml up                  (router, service, scenario, viewer)

# --- build: the package and its dependencies into a virtual environment ------------------------
FROM python:3.11-slim AS build
ENV PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /src
COPY pyproject.toml setup.py README.md LICENSE ./
COPY kernels ./kernels
COPY service ./service
COPY clients ./clients
RUN python -m venv /opt/neuroplan && /opt/neuroplan/bin/pip install --no-cache-dir . \
    && rm -rf /opt/neuroplan/lib/python3.11/site-packages/rerun_cli
# rerun_cli is the native desktop viewer (a third of the environment); the service serves the web
# viewer from rerun_bindings, and a desktop viewer runs on the host.

# --- run: the environment alone, without the sources, pip's build tools or apt's lists ---------
FROM python:3.11-slim
# Taichi 1.7.4 links libX11 even when it never opens a window; the slim base lacks it.
RUN apt-get update && apt-get install -y --no-install-recommends libx11-6 \
    && apt-get clean && rm -rf /var/lib/apt/lists/*
COPY --from=build /opt/neuroplan /opt/neuroplan
ENV PATH=/opt/neuroplan/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    TI_SKIP_VERSION_CHECK=ON
RUN useradd --create-home --uid 1000 neuroplan

USER neuroplan
WORKDIR /home/neuroplan
# Compile every kernel the service uses at the default 64^3 grid, once, into the user's cache.
RUN python -c "from neuroplan.service import Planner; \
from neuroplan.service.planning.warm_up import warm_up; \
print(f'kernels compiled in {warm_up(Planner(\"puma560\", cells=64)):.0f} s')"

# Standalone (docker run -p 7447:7447 neuroplan): a peer listening on every interface. The
# compose file switches to client mode connected to the router instead.
ENV NEUROPLAN_LISTEN=tcp/0.0.0.0:7447
EXPOSE 7447/tcp 9090/tcp 9876/tcp

# Healthy when the service's loop answers a `world` query (through NEUROPLAN_CONNECT, or the
# local listener).
HEALTHCHECK --interval=10s --timeout=10s --start-period=120s --retries=3 \
    CMD ["neuroplan", "--log-level", "ERROR", "world", "--timeout", "5"]

CMD ["neuroplan", "serve"]
