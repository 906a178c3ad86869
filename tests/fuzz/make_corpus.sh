#!/usr/bin/env bash
# Regenerates the seed corpora in corpus/ from the reference DS-TWR vectors and a few
# hand-written inputs (protoc encodes the SampleBatch seeds from text format). The corpora are
# committed; run this only to change them.
set -euo pipefail
cd "$(dirname "$0")"
root=../..
# Only the corpora made here: the sample_log and fleet_file seeds are hand-written files.
generated=(ds_twr reference sample_batch token_file flags)
for d in "${generated[@]}"; do rm -rf "corpus/$d" && mkdir -p "corpus/$d"; done

# ds_twr: six 5-byte little-endian stamps and a 4-byte pair delay, from the reference vectors.
python3 - "$root/tests/data/ds_twr_exchanges.csv" <<'PY'
import csv, struct, sys
with open(sys.argv[1]) as f:
    for n, row in enumerate(csv.DictReader(f)):
        if n >= 12:
            break
        stamps = [int(row[k]) for k in ("poll_tx", "poll_rx", "resp_tx", "resp_rx", "final_tx", "final_rx")]
        delay = round(float(row["delay_a_ticks"]) + float(row["delay_b_ticks"]))
        data = b"".join(s.to_bytes(5, "little") for s in stamps) + struct.pack("<i", delay)
        open(f"corpus/ds_twr/vector{n:02d}", "wb").write(data)
PY

# reference: byte 0 even = a --reference spec, odd = a pairs CSV.
printf '\0jig:2' > corpus/reference/jig
printf '\0surveyed' > corpus/reference/surveyed
printf '\0jig:1.5, surveyed' > corpus/reference/mixed
printf '\1a,b,distance_m\nA0,A1,4.25\n# comment\n"A1","A2", 3\n' > corpus/reference/pairs
printf '\1distance_m,b,a,note\r\n2,B,A,x\r\n' > corpus/reference/pairs_reordered

# sample_batch: serialized uwb.v1.SampleBatch messages.
encode() { protoc --encode=uwb.v1.SampleBatch -I "$root/proto" uwb/v1/ingest.proto > "corpus/sample_batch/$1"; }
sample='initiator: "A0" responder: "T1" poll_tx: 54314238 poll_rx: 407433567217
  resp_tx: 407452736114 resp_rx: 73550392 final_tx: 105499831 final_rx: 407484750763'
encode valid <<<"gateway_id: \"gw-1\" batch_seq: 1 samples { $sample time_ns: 1767225000000000000 seq: 7 }"
encode seqless <<<"gateway_id: \"gw-1\" batch_seq: 2 samples { $sample }"
encode mixed <<<"gateway_id: \"gw-2\" batch_seq: 3 samples { $sample seq: 1 } samples { initiator: \"A0\" responder: \"A0\" seq: 2 } samples { $sample seq: 3 rx_power_dbm: -80.5 }"
encode bad_gateway <<<"gateway_id: \"gw\\n2\" batch_seq: 4 samples { $sample }"

# token_file: server token files (and the same bytes as a client's one-token file).
printf '# site tokens\ngateway 0123456789abcdef0 gw-hall\n\n  # ops team\noperator fedcba98765432100\nviewer viewer-token-000000\n' > corpus/token_file/roles
printf 'operator abc#defghijklmnop0123 ops\r\n\tviewer\tviewer-token-111111\t\n' > corpus/token_file/hash_tabs
printf '  gateway-token-0123456789\n' > corpus/token_file/client_token
printf 'admin 0123456789abcdef0\n' > corpus/token_file/bad_role

# flags: NUL-separated words; "env:" words are environment entries.
python3 - <<'PY'
def write(name, words):
    open(f"corpus/flags/{name}", "wb").write(b"\0".join(words))
write("mixed", [b"--listen", b"127.0.0.1:0", b"--samples=10", b"--json", b"positional", b"--distance", b"3.5"])
write("env", [b"-h", b"env:UWB_SAMPLES=12", b"env:UWB_JSON=false", b"env:UWB_TYPO=1"])
write("bad_values", [b"--max-streams-gateway", b"-1", b"--insecure-no-auth=yes"])
write("unknown", [b"--sample", b"3", b"--", b"--token-file"])
PY
