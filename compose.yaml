# The RMAE bus as containers: one zenohd router and one container per service, all from one
# image (Dockerfile). Choose the gateway with a profile:
#   docker compose --profile sim up --build      # the MuJoCo twin
#   docker compose --profile hw up --build       # a ROS 2 robot over rmw_zenoh
# `rmae up --profile sim` runs the same services as local processes (a Python router in place of
# zenohd). All configuration is environment: RMAE_* for every service, RMAE_<SERVICE>_* for one.
# Every service has its own bus identity (its secret, mounted at /run/secrets/rmae_identity);
# zenohd admits only those users and allows each what bus/access.py grants (deploy/zenohd.json5,
# generated). Create the credentials once: `python -m launcher.credentials` (deploy/README.md).
name: rmae

x-env: &env
  RMAE_ROBOT: ${RMAE_ROBOT:-elbow1}
  RMAE_ZENOH_MODE: client
  RMAE_ZENOH_CONNECT: tcp/zenohd:7447
  RMAE_LOCKSTEP: ${RMAE_LOCKSTEP:-false}
  RMAE_LOG_LEVEL: ${RMAE_LOG_LEVEL:-INFO}
  RMAE_ZENOH_CREDENTIALS: /run/secrets/rmae_identity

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
    secrets:
      - rmae_users
    ports:
      # the REST plugin (8000) is not published: access control does not reach it
      - "7447:7447"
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
    secrets: [{source: rmae_gateway, target: rmae_identity}]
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
    secrets: [{source: rmae_gateway, target: rmae_identity}]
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
    secrets: [{source: rmae_model_store, target: rmae_identity}]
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
    secrets: [{source: rmae_learner, target: rmae_identity}]
    command: ["python", "-m", "services.learner"]
    cpu_shares: 128  # off the control path: the gateway, router and controller come first
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "bus.health", "learner"]
    environment:
      <<: *env
      RMAE_LEARNER_CHECK_WAIT_S: ${RMAE_LEARNER_CHECK_WAIT_S:-5.0}
      RMAE_LEARNER_ONLINE_LR: ${RMAE_LEARNER_ONLINE_LR:-0.001}
      RMAE_LEARNER_VERIFY: ${RMAE_LEARNER_VERIFY:-on}

  controller:
    <<: *service
    secrets: [{source: rmae_controller, target: rmae_identity}]
    command: ["python", "-m", "services.controller"]
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "bus.health", "controller"]
    environment:
      <<: *env
      RMAE_CONTROLLER_TENSION_BOUND: ${RMAE_CONTROLLER_TENSION_BOUND:-none}

  estimator:
    <<: *service
    secrets: [{source: rmae_estimator, target: rmae_identity}]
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
    secrets: [{source: rmae_detector, target: rmae_identity}]
    command: ["python", "-m", "services.detector"]
    cpu_shares: 128  # off the control path: the gateway, router and controller come first
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "bus.health", "detector"]
    environment:
      <<: *env

  verifier:
    <<: *service
    secrets: [{source: rmae_verifier, target: rmae_identity}]
    command: ["python", "-m", "services.verifier"]
    healthcheck:
      <<: *health
      test: ["CMD", "python", "-m", "bus.health", "verifier"]
    environment:
      <<: *env
      RMAE_VERIFIER_BACKUP_RATIO: ${RMAE_VERIFIER_BACKUP_RATIO:-0.5}
      RMAE_VERIFIER_VERIFY: ${RMAE_VERIFIER_VERIFY:-on}

volumes:
  model-store-data: {}

# one file per identity, created by `python -m launcher.credentials` (mode 0600, outside the repo)
secrets:
  rmae_users:
    file: ${RMAE_CREDENTIALS_DIR:-~/.config/rmae/credentials}/users.txt
  rmae_gateway:
    file: ${RMAE_CREDENTIALS_DIR:-~/.config/rmae/credentials}/gateway.json
  rmae_model_store:
    file: ${RMAE_CREDENTIALS_DIR:-~/.config/rmae/credentials}/model_store.json
  rmae_learner:
    file: ${RMAE_CREDENTIALS_DIR:-~/.config/rmae/credentials}/learner.json
  rmae_controller:
    file: ${RMAE_CREDENTIALS_DIR:-~/.config/rmae/credentials}/controller.json
  rmae_estimator:
    file: ${RMAE_CREDENTIALS_DIR:-~/.config/rmae/credentials}/estimator.json
  rmae_detector:
    file: ${RMAE_CREDENTIALS_DIR:-~/.config/rmae/credentials}/detector.json
  rmae_verifier:
    file: ${RMAE_CREDENTIALS_DIR:-~/.config/rmae/credentials}/verifier.json
