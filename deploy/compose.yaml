# uwb-server stack (plain Docker Compose format; podman-compose runs it too):
#   docker compose -f deploy/compose.yaml up -d                  # the server
#   docker compose -f deploy/compose.yaml --profile sim up -d    # and a simulated site
# Needs a token file first (README, "Docker"): UWB_TOKENS_FILE, default deploy/secrets/tokens.txt,
# owned by uid 10001 (the image's user) and mode 600.
name: uwb

services:
  uwb-server:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    image: ${UWB_IMAGE:-uwb-server:latest}
    restart: unless-stopped
    ports:
      - "${UWB_PORT:-50051}:50051"
    volumes:
      - uwb-data:/data
      - ${UWB_TOKENS_FILE:-./secrets/tokens.txt}:/run/secrets/uwb-tokens:ro
    environment:
      UWB_AUTH_TOKENS: /run/secrets/uwb-tokens
      # Inside the container the server listens on 0.0.0.0 to be reachable through the
      # published port; without TLS that needs this flag. Every call still needs a token. On
      # an untrusted network mount a certificate and key instead and remove this line:
      #   UWB_TLS_CERT: /run/secrets/uwb-tls.crt
      #   UWB_TLS_KEY: /run/secrets/uwb-tls.key
      UWB_ALLOW_INSECURE_REMOTE: "true"
      UWB_LOG_LEVEL: ${UWB_LOG_LEVEL:-info}
      # Positions, calibration activations and presence to the mosquitto service below
      # (README "MQTT"); UWB_MQTT_URL= (empty) turns it off. No depends_on: the server starts
      # without the broker and connects when it is up (backoff), as with any remote broker.
      UWB_MQTT_URL: ${UWB_MQTT_URL-mqtt://mosquitto:1883}
      UWB_MQTT_SITE: ${UWB_MQTT_SITE:-site}
    healthcheck:
      test: ["CMD", "/bin/sh", "/usr/local/bin/uwb-healthcheck"]
      interval: 10s
      timeout: 5s
      start_period: 10s
      retries: 3
    stop_signal: SIGTERM
    stop_grace_period: 10s

  # The site's MQTT broker (Debian's mosquitto, deploy/mqtt/Dockerfile): subscribe with
  # `mosquitto_sub -h localhost -p 1883 -v -t 'uwb/#'`. For a site bridged to a central broker
  # use deploy/mqtt/site-broker.conf instead of deploy/mqtt/mosquitto.conf.
  mosquitto:
    build:
      context: ..
      dockerfile: deploy/mqtt/Dockerfile
    image: ${UWB_MQTT_IMAGE:-uwb-mosquitto:latest}
    restart: unless-stopped
    ports:
      - "${UWB_MQTT_PORT:-1883}:1883"
    volumes:
      - mqtt-data:/var/lib/mosquitto

  # A simulated gateway: registers a surveyed site (8 anchors) and streams it with two tags
  # walking, 60 s of exchanges at a time in about real time (another seed each round), so
  # `uwbctl positions` shows live fixes. Tokens come from the same file.
  gateway-sim:
    image: ${UWB_IMAGE:-uwb-server:latest}
    profiles: ["sim"]
    depends_on:
      uwb-server:
        condition: service_healthy
    volumes:
      - ${UWB_TOKENS_FILE:-./secrets/tokens.txt}:/run/secrets/uwb-tokens:ro
    working_dir: /tmp
    entrypoint: ["/bin/sh", "-c"]
    command:
      - |
        set -e
        # field 2 of the first line of a role; field 3 is a gateway token's gateway name
        token() { awk -v role="$$1" -v f="$${2:-2}" '$$1 == role { print $$f; exit }' \
          /run/secrets/uwb-tokens; }
        name=$$(token gateway 3)
        uwb-sim site --anchors 8 --tags 0 --fleet fleet.csv --out /dev/null
        UWB_TOKEN=$$(token operator) uwbctl --server uwb-server:50051 devices import fleet.csv
        seed=1
        while true; do
          UWB_TOKEN=$$(token gateway) uwb-sim gateway --server uwb-server:50051 --seed $$seed \
            --anchors 8 --tags 2 --anchor-samples 20 --duration 60 --rate 200 --gateway "$${name:-sim-gw}"
          seed=$$((seed + 1))
        done

volumes:
  uwb-data:
  mqtt-data:
