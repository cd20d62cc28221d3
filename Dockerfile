# The vgai image: world, agents, recorder, replay and viz all run from it (docker-compose.yml).
#   docker build -t vgai .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 \
    MUJOCO_GL=egl PYOPENGL_PLATFORM=egl OMP_NUM_THREADS=1

# Mesa EGL/llvmpipe (and OSMesa as a fallback) for MuJoCo's offscreen camera rendering.
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libglx-mesa0 libosmesa6 \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /app
# torch first and pinned to the CPU build: an unpinned resolve pulls a multi-GB CUDA wheel.
ARG TORCH_INDEX=https://download.pytorch.org/whl/cpu
RUN pip install "torch==2.13.0" --index-url "${TORCH_INDEX}"

COPY pyproject.toml README.md ./
COPY vgai_world ./vgai_world
COPY vgai_agent ./vgai_agent
COPY vgai_train ./vgai_train
COPY vgai ./vgai
RUN pip install . && mkdir -p /app/recordings

# Every service overrides this with its own `vgai <command>` line.
CMD ["vgai", "--help"]
