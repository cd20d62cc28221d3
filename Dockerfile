# The vgai runtime image: world, agents, recorder, router and replay run from it
# (docker-compose.yml). `vgai viz` needs the [viz] extra (and its Foxglove live view the
# [foxglove] one), which this image leaves out unless EXTRAS says otherwise (the compose file's
# live viewer image, vgai-viz, is built with EXTRAS=viz,foxglove).
#   docker build -t vgai .
#   docker build -t vgai --build-arg BASE_IMAGE=mirror/python:3.11-slim \
#     --build-arg PIP_INDEX_URL=https://mirror/simple --build-arg TORCH_INDEX=https://mirror/cpu .
ARG BASE_IMAGE=python:3.11-slim
FROM ${BASE_IMAGE}

# Package indexes: PIP_INDEX_URL for everything, TORCH_INDEX for the CPU build of torch (the
# public index's torch is the CUDA build, GBs of nvidia-* wheels).
ARG PIP_INDEX_URL=https://pypi.org/simple
ARG TORCH_INDEX=https://download.pytorch.org/whl/cpu

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_INDEX_URL=${PIP_INDEX_URL} \
    MUJOCO_GL=egl PYOPENGL_PLATFORM=egl OMP_NUM_THREADS=1 \
    HOME=/tmp VGAI_CHECKPOINTS=/checkpoints:/app/checkpoints

# Mesa EGL/llvmpipe (and OSMesa as a fallback) for MuJoCo's offscreen camera rendering.
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libglx-mesa0 libosmesa6 \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /app
# Exact versions (constraints.txt): torch alone from the CPU index, then vgai's runtime
# dependencies and those of the optional extras named in EXTRAS (comma-separated, default none),
# read from pyproject.toml; a layer of its own, so code changes rebuild fast.
ARG EXTRAS=
COPY constraints.txt pyproject.toml ./
RUN pip install --no-deps --index-url "${TORCH_INDEX}" "$(grep -E '^torch==' constraints.txt)" \
 && python -c "import os, tomllib; p = tomllib.load(open('pyproject.toml', 'rb'))['project']; \
print('\n'.join(p['dependencies'] + [d for e in os.environ['EXTRAS'].split(',') if e \
for d in p['optional-dependencies'][e]]))" > /tmp/deps.txt \
 && pip install -c constraints.txt -r /tmp/deps.txt && rm /tmp/deps.txt

COPY README.md ./
COPY vgai_world ./vgai_world
COPY vgai_agent ./vgai_agent
COPY vgai_train ./vgai_train
COPY vgai ./vgai
RUN pip install --no-deps -c constraints.txt . && rm -rf build *.egg-info \
 && mkdir -p /app/recordings /checkpoints && chmod 1777 /app/recordings
# Shipped trained controllers: `--checkpoint NAME` finds checkpoints/NAME here ($VGAI_CHECKPOINTS).
COPY checkpoints ./checkpoints

# Every service overrides this with its own `vgai <command>` line.
CMD ["vgai", "--help"]
