# The RMAE bus as containers: one zenohd router and one container per service, all from one
# image (Dockerfile). Choose the gateway with a profile:
#   docker compose --profile sim up --build      # the MuJoCo twin
#   docker compose --profile hw up --build       # a ROS 2 robot over rmw_zenoh
# `rmae up --profile sim` runs the same services as local processes (a Python router in place of
# zenohd). All configuration is environment: RMAE_* for every service, RMAE_<SERVICE>_* for one.
name: rmae

x-env: &env
  RMAE_ROBOT: ${RMAE_ROBOT:-elbow1}
  RMAE_ZENOH_MODE: client
  RMAE_ZENOH_CONNECT: tcp/zenohd:7447
  RMAE_LOCKSTEP: ${RMAE_LOCKSTEP:-false}
  RMAE_LOG_LEVEL: ${RMAE_LOG_LEVEL:-INFO}

x-health: &health
  interval: 10s
  timeout: 5s
  retries: 3
  start_period: 60s  # the learner may train its initial model first

x-service: &service
  image: rmae-bus:0.1.0
  build:
    context: .
    dockerfile: Dockerfile
  init: true
  restart: unless-stopped
  stop_grace_period: 10s
  depends_on:
    zenohd:
      condition: service_healthy

services:
  zenohd:
    image: eclipse/zenoh:1.10.2
    init: true
    restart: unless-stopped
    command: ["-c", "/etc/zenoh/zenohd.json5"]
    volumes:
      - ./deploy/zenohd.json5:/etc/zenoh/zenohd.json5:ro
    ports:
      - "7447:7447"
      - "8000:8000"
    environment:
      RUST_LOG: ${RUST_LOG:-info}
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:8000/@/*/router"]
      interval: 5s
      timeout: 3s
      retries: 10
      start_period: 2s

  gateway-sim:
    <<: *service
    profiles: ["sim"]
    command: ["python", "-m", "hw_gateway"]
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "bus.health", "gateway"]
    environment:
      <<: *env
      RMAE_GATEWAY_BACKEND: '{"kind": "sim"}'

  gateway-hw:
    <<: *service
    profiles: ["hw"]
    command: ["python", "-m", "hw_gateway"]
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "bus.health", "gateway"]
    environment:
      <<: *env
      RMAE_GATEWAY_BACKEND: '{"kind": "ros2"}'

  model-store:
    <<: *service
    command: ["python", "-m", "services.model_store"]
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "bus.health", "model_store"]
    environment:
      <<: *env
      RMAE_MODEL_STORE_ROOT: /data/models
    volumes:
      - model-store-data:/data

  learner:
    <<: *service
    command: ["python", "-m", "services.learner"]
    cpu_shares: 128  # off the control path: the gateway, router and controller come first
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "bus.health", "learner"]
    environment:
      <<: *env
      RMAE_LEARNER_CHECK_WAIT_S: ${RMAE_LEARNER_CHECK_WAIT_S:-5.0}
      RMAE_LEARNER_ONLINE_LR: ${RMAE_LEARNER_ONLINE_LR:-0.001}

  controller:
    <<: *service
    command: ["python", "-m", "services.controller"]
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "bus.health", "controller"]
    environment:
      <<: *env
      RMAE_CONTROLLER_TENSION_BOUND: ${RMAE_CONTROLLER_TENSION_BOUND:-none}

  estimator:
    <<: *service
    command: ["python", "-m", "services.estimator"]
    cpu_shares: 128  # off the control path: the gateway, router and controller come first
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "bus.health", "estimator"]
    environment:
      <<: *env
      RMAE_ESTIMATOR_METHOD: ${RMAE_ESTIMATOR_METHOD:-A_prime}
      RMAE_ESTIMATOR_A_PRIME_START: ${RMAE_ESTIMATOR_A_PRIME_START:-substituted}

  detector:
    <<: *service
    command: ["python", "-m", "services.detector"]
    cpu_shares: 128  # off the control path: the gateway, router and controller come first
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "bus.health", "detector"]
    environment:
      <<: *env

  verifier:
    <<: *service
    command: ["python", "-m", "services.verifier"]
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "bus.health", "verifier"]
    environment:
      <<: *env
      RMAE_VERIFIER_BACKUP_RATIO: ${RMAE_VERIFIER_BACKUP_RATIO:-0.5}

volumes:
  model-store-data: {}
