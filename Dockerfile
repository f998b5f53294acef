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
RUN /opt/overture/bin/pip install . \
 && /opt/overture/bin/python -c "import imageio_ffmpeg; print(imageio_ffmpeg.get_ffmpeg_exe())"

# -- runtime: the environment and nothing to build with -------------------------------------
FROM python:3.11-slim AS runtime

RUN groupadd --system --gid 10001 overture \
 && useradd --system --uid 10001 --gid overture --home-dir /home/overture --create-home \
        --shell /usr/sbin/nologin overture \
 && mkdir -p /data/files \
 && chown -R overture:overture /data

COPY --from=build /opt/overture /opt/overture

# OVERTURE_* are read by service/settings.py. The job table and the queue have no default
# here on purpose: without OVERTURE_DATABASE_URL / OVERTURE_QUEUE_URL the image runs the
# embedded mode (SQLite under /data), which is right for one container and wrong for several.
ENV PATH=/opt/overture/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    NUMBA_CACHE_DIR=/opt/overture/numba-cache \
    OVERTURE_HOST=0.0.0.0 \
    OVERTURE_PORT=8000 \
    OVERTURE_DATA_DIR=/data \
    OVERTURE_FILES_DIR=/data/files

# Compile the engine's numba kernels into the image (each axis and interpolation), so a new
# worker container's first job does not spend most of a minute compiling them.
RUN python -c "from PIL import Image; Image.new('RGB', (32, 24), 'teal').save('/tmp/warm.png')" \
 && for axis in vertical horizontal; do \
      for interpolation in nearest bilinear bicubic; do \
        overture render /tmp/warm.png -o /tmp/warm.mp4 --frames 3 --hold 1 --axis $axis \
          --interpolation $interpolation --thumbnails /tmp/warm-thumbs || exit 1; \
      done; \
    done \
 && rm -rf /tmp/warm.png /tmp/warm.mp4 /tmp/warm-thumbs \
 && chown -R overture:overture /opt/overture/numba-cache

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
