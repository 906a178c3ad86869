# Mosquitto from Debian 12 for deploy/compose.yaml (the same base and package source as the
# uwb-server image; no other registry): `docker compose -f deploy/compose.yaml up -d mosquitto`.
FROM debian:bookworm-slim
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends mosquitto \
 && rm -rf /var/lib/apt/lists/* /var/cache/apt/* /var/log/apt /var/log/dpkg.log \
 && mkdir -p /var/lib/mosquitto && chown mosquitto:mosquitto /var/lib/mosquitto
COPY deploy/mqtt/mosquitto.conf /etc/mosquitto/mosquitto.conf
VOLUME /var/lib/mosquitto
EXPOSE 1883
USER mosquitto
ENTRYPOINT ["/usr/sbin/mosquitto", "-c", "/etc/mosquitto/mosquitto.conf"]
