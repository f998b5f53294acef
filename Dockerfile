# One image for every Overture process: `overture api`, `overture worker`, `overture migrate`
# and the single-host `overture serve` (the default command). See "Scaling out" in README.md.
#
#   docker build -t overture .
#   docker compose up --scale worker=4

# -- build: the project and its wheels in a virtual environment ----------------------------
FROM python:3.11-slim AS build

ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
RUN python -m venv /opt/overture
WORKDIR /src
# Only what the package needs; tests, benchmarks and local data stay out (.dockerignore).
COPY pyproject.toml README.md ./
COPY engine ./engine
COPY service ./service
# imageio-ffmpeg's wheel carries a static ffmpeg, so the image needs no ffmpeg package.
# The kernels (engine/_compiled_*.py) are compiled ahead of time (numba's pycc links them
# with gcc) for a portable x86-64 level (v3: AVX2, any server CPU since 2013), not this
# builder's CPU: the image may run on other machines.
RUN apt-get update -q \
 && apt-get install -y -q --no-install-recommends gcc libc6-dev \
 && rm -rf /var/lib/apt/lists/*
RUN /opt/overture/bin/pip install . \
 && /opt/overture/bin/python -c "import imageio_ffmpeg; print(imageio_ffmpeg.get_ffmpeg_exe())" \
 && /opt/overture/bin/python -m engine.build_kernels --cpu x86-64-v3 --force

# -- runtime: the environment and nothing to build with -------------------------------------
FROM python:3.11-slim AS runtime

RUN groupadd --system --gid 10001 overture \
 && useradd --system --uid 10001 --gid overture --home-dir /home/overture --create-home \
        --shell /usr/sbin/nologin overture \
 && mkdir -p /data/files /data/scratch \
 && chown -R overture:overture /data

COPY --from=build /opt/overture /opt/overture

# OVERTURE_* are read by service/settings.py. The job table and the queue have no default
# here on purpose: without OVERTURE_DATABASE_URL / OVERTURE_QUEUE_URL the image runs the
# embedded mode (SQLite under /data), which is right for one container and wrong for several.
ENV PATH=/opt/overture/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    OVERTURE_HOST=0.0.0.0 \
    OVERTURE_PORT=8000 \
    OVERTURE_DATA_DIR=/data \
    OVERTURE_FILES_DIR=/data/files

# The ahead-of-time kernel must be the one that runs (not numba's JIT, which would compile
# for most of a minute in every new worker container): a render proves it.
RUN python -c "from PIL import Image; Image.new('RGB', (32, 24), 'teal').save('/tmp/smoke.png')" \
 && overture render /tmp/smoke.png -o /tmp/smoke.mp4 --frames 3 --hold 1 \
 && python -c "from engine.kernels import kernel_build; assert kernel_build() == 'aot', kernel_build()" \
 && rm -f /tmp/smoke.png /tmp/smoke.mp4

USER overture
WORKDIR /home/overture
# The files folder is shared by every host: mount the same volume (or network file system)
# here in the API and worker containers.
VOLUME ["/data/files"]
EXPOSE 8000

# No curl in a slim image: the interpreter does the probe. Worker containers, which serve no
# HTTP, override this check in compose.yaml.
HEALTHCHECK --interval=10s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen('http://127.0.0.1:' + os.environ.get('OVERTURE_PORT', '8000') + '/healthz', timeout=4)"]

CMD ["overture", "serve"]
