#!/usr/bin/env python3
"""Checks that every project include goes down the layers, and fails naming each one that does
not. Run by the test command (deploy/test.sh); `python3 deploy/check-layers.py` from anywhere.

The layers, lowest first; a folder may include its own headers and those of the layers listed
for it ("generated" is the protobuf and gRPC code of proto/):
  server/core    domain types and maths (ranging, calibration, positioning, zones): nothing
  server/util    logging, flags, clocks: core
  storage        the SQLite store: core, util
  server/{ingest,jobs,live}   ingest policy, calibration jobs, the live tracker: core, util,
                 storage
  server/zones   the zone monitor: the above and live
  proto          the JSON printer over the generated messages: generated
  server/rpc     the gRPC services: all of the above
  server/http, server/mqtt    the other edges: all of the above but rpc and ingest/jobs
  client         uwbctl and the gateway library: core, util, generated
  client/sim     the simulator: client, core, util, generated
  server/*.cc    main: anything but tests/; tests/: anything.
KNOWN lists today's exceptions, to go with issue 8's wire layer (proto <-> domain conversion
and status mapping used by every edge and the client) and the server's assembly moving to
main. An include in KNOWN that is gone fails too, so the list only shrinks.
"""
import os
import re
import subprocess
import sys

BASE = {"server/core", "server/util"}
ALLOWED = {
    "server/core": set(),
    "server/util": {"server/core"},
    "storage": set(BASE),
    "server/ingest": BASE | {"storage"},
    "server/jobs": BASE | {"storage"},
    "server/live": BASE | {"storage"},
    "server/zones": BASE | {"storage", "server/live"},
    "proto": {"generated"},
    "server/rpc": BASE | {"storage", "server/ingest", "server/jobs", "server/live",
                          "server/zones", "proto", "generated"},
    "server/http": BASE | {"storage", "server/live", "server/zones", "proto", "generated"},
    "server/mqtt": BASE | {"storage", "server/live", "server/zones", "proto", "generated"},
    "client": BASE | {"generated"},
    "client/sim": BASE | {"client", "generated"},
}

KNOWN = {
    # The client and the other edges use the rpc folder's conversions and status mapping: the
    # wire layer to be.
    ("client/backup.cc", "server/rpc/status.h"),
    ("client/gateway_stream.cc", "server/rpc/sample_convert.h"),
    ("client/gateway_stream.cc", "server/rpc/status.h"),
    ("client/uwbctl/calibration_commands.cc", "server/rpc/reference_spec.h"),
    ("client/uwbctl/main.cc", "server/rpc/status.h"),
    ("client/uwbctl/zones_commands.cc", "server/rpc/status.h"),
    ("server/http/api_routes.cc", "server/rpc/status.h"),
    ("server/http/feed.cc", "server/rpc/position_convert.h"),
    ("server/http/feed.cc", "server/rpc/zone_convert.h"),
    ("server/mqtt/payloads.cc", "server/rpc/position_convert.h"),
    # The HTTP edge shares the gRPC edge's listener, TLS, token and stream-limit code.
    ("server/http/http_server.cc", "server/rpc/listen_address.h"),
    ("server/http/http_server.cc", "server/rpc/tls_files.h"),
    ("server/http/http_server.h", "server/rpc/auth.h"),
    ("server/http/http_server.h", "server/rpc/ingest_counters.h"),
    ("server/http/http_server.h", "server/rpc/stream_limits.h"),
    ("server/http/metrics.h", "server/rpc/ingest_counters.h"),
    ("server/http/metrics.h", "server/rpc/stream_limits.h"),
    ("server/http/static_routes.h", "server/rpc/auth.h"),
    # The server's assembly (every edge together) lives in rpc, not main.
    ("server/rpc/server.h", "server/http/http_server.h"),
    ("server/rpc/server.h", "server/mqtt/publisher.h"),
}

INCLUDE = re.compile(r'\s*#\s*include\s+"([^"]+)"')


def layer(path):
    parts = path.split("/")
    if parts[0] == "server":
        if len(parts) == 2:
            return "server/main"
        return "server/core" if parts[1] == "core" else "server/" + parts[1]
    if parts[0] == "client":
        return "client/sim" if len(parts) > 2 and parts[1] == "sim" else "client"
    if parts[0] in ("uwb", "grpc"):
        return "generated"  # uwb/v1/*.pb.h, grpc/health/...: generated from proto/
    return parts[0]


def main():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    os.chdir(root)
    files = subprocess.run(["git", "ls-files", "*.cc", "*.h"], capture_output=True, text=True,
                           check=True).stdout.split()
    bad, seen = [], set()
    for path in files:
        own = layer(path)
        if own not in ALLOWED:
            continue  # main, tests
        with open(path, errors="replace") as f:
            for number, line in enumerate(f, 1):
                m = INCLUDE.match(line)
                if not m:
                    continue
                target = layer(m.group(1))
                if target not in ALLOWED and target not in ("generated", "tests"):
                    continue  # a third-party header ("absl/...", "gtest/...")
                if target == own or target in ALLOWED[own]:
                    continue
                if (path, m.group(1)) in KNOWN:
                    seen.add((path, m.group(1)))
                    continue
                bad.append(f"  {path}:{number}: includes {m.group(1)} ({own} may include "
                           f"{', '.join(sorted(ALLOWED[own])) or 'only itself'})")
    stale = sorted(KNOWN - seen)
    if bad or stale:
        if bad:
            print("includes that go against the layers (deploy/check-layers.py):", file=sys.stderr)
            print("\n".join(bad), file=sys.stderr)
        for path, include in stale:
            print(f"  KNOWN lists {path} -> {include}, which is gone: take it out",
                  file=sys.stderr)
        return 1
    print(f"    {len(files)} files: every include goes down the layers "
          f"({len(KNOWN)} known exceptions)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
