#!/usr/bin/env python3
"""Checks that every project include goes down the layers, and fails naming each one that does
not. Run by the test command (deploy/test.sh); `python3 deploy/check-layers.py` from anywhere.

The layers, lowest first; a folder may include its own headers and those of the layers listed
for it ("generated" is the protobuf and gRPC code of proto/):
  server/core    domain types and maths (ranging, calibration, positioning, zones; the fleet,
                 fixes and job records): nothing
  server/util    logging, flags, clocks: core
  storage        the SQLite store: core, util
  server/wire    proto <-> domain conversions and status mapping: core, generated
  server/edge    what every listener shares (addresses, TLS, tokens and roles, stream limits,
                 ingest counters): core, util
  server/{ingest,jobs,live}   ingest policy, calibration jobs, the live tracker: core, util,
                 storage
  server/zones   the zone monitor: the above and live
  proto          the JSON printer over the generated messages: generated
  server/rpc     the gRPC services: all of the above
  server/http, server/mqtt    the other edges: all of the above but rpc and ingest/jobs
  client         uwbctl and the gateway library: core, util, wire, generated
  client/sim     the simulator: client, core, util, wire, generated
  server/*.cc    main and the assembled server (uwb_server.h): anything but tests/; tests/:
                 anything.
KNOWN lists exceptions still to go; an include in KNOWN that is gone fails too, so the list only
shrinks.
"""
import os
import re
import subprocess
import sys

BASE = {"server/core", "server/util"}
EDGES = BASE | {"storage", "server/wire", "server/edge", "server/live", "server/zones", "proto",
                "generated"}
ALLOWED = {
    "server/core": set(),
    "server/util": {"server/core"},
    "storage": set(BASE),
    "server/wire": {"server/core", "generated"},
    "server/edge": set(BASE),
    "server/ingest": BASE | {"storage"},
    "server/jobs": BASE | {"storage"},
    "server/live": BASE | {"storage"},
    "server/zones": BASE | {"storage", "server/live"},
    "proto": {"generated"},
    "server/rpc": EDGES | {"server/ingest", "server/jobs"},
    "server/http": EDGES,
    "server/mqtt": EDGES,
    "client": BASE | {"server/wire", "generated"},
    "client/sim": BASE | {"client", "server/wire", "generated"},
}

KNOWN = set()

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
