#!/usr/bin/env python3
"""Parses Prometheus text exposition (stdin) with the reference client library's parser
(Debian's python3-prometheus-client) and prints the families as JSON for the C++ test:
{"family": {"type": "...", "samples": [{"name": ..., "labels": {...}, "value": ...}]}}.
A text the parser refuses exits non-zero with its error."""
import json
import sys

from prometheus_client.parser import text_string_to_metric_families

families = {}
for family in text_string_to_metric_families(sys.stdin.read()):
    if family.name in families:
        sys.exit(f"family {family.name} appears twice")
    families[family.name] = {
        "type": family.type,
        "samples": [
            {"name": s.name, "labels": dict(s.labels), "value": s.value} for s in family.samples
        ],
    }
json.dump(families, sys.stdout)
