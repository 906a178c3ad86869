#!/bin/sh
# The image's HEALTHCHECK: uwbctl health against the server in this container. With TLS
# (UWB_TLS_CERT set) the server's own certificate is the CA and the name checked is
# HEALTHCHECK_TLS_NAME (default localhost), so a self-signed certificate for the site works.
port=${UWB_LISTEN##*:}
if [ -n "${UWB_TLS_CERT:-}" ]; then
  exec uwbctl --server "localhost:${port:-50051}" --tls-ca "$UWB_TLS_CERT" \
    --tls-server-name "${HEALTHCHECK_TLS_NAME:-localhost}" health
fi
exec uwbctl --server "127.0.0.1:${port:-50051}" health
