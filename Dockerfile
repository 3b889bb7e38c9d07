# One image for every RMAE service (compose.yaml picks the command per container).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

WORKDIR /app

# MuJoCo loads its GL backend (EGL when headless) at import: the slim image lacks the libraries
RUN apt-get update \
    && apt-get install -y --no-install-recommends libegl1 libgl1 libopengl0 \
    && rm -rf /var/lib/apt/lists/*

# torch first, CPU-only, from the PyTorch index (the default index would pull CUDA wheels)
RUN pip install --index-url https://download.pytorch.org/whl/cpu torch==2.13.0

COPY pyproject.toml README.md ./
COPY schemas/ schemas/
COPY rmae/ rmae/
COPY robot/ robot/
COPY sim_plant/ sim_plant/
COPY bus/ bus/
COPY hw_gateway/ hw_gateway/
COPY services/ services/
COPY launcher/ launcher/
COPY experiments/ experiments/
COPY bench/ bench/
COPY cli/ cli/
# check the installed package (not the sources in /app): imports and the shipped robots
RUN pip install . \
    && cd / && python -c "import mujoco, sim_plant, hw_gateway, bus, launcher; \
from schemas.robots import load_robot; load_robot('elbow1'); load_robot('arm5')"

# run as a plain user; /data is the model-store's volume
RUN useradd --create-home --uid 1000 rmae && mkdir -p /data && chown rmae:rmae /data
USER rmae
WORKDIR /home/rmae

CMD ["python", "-m", "bus.router", "--listen", "tcp/0.0.0.0:7447"]
