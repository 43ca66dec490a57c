#!/usr/bin/env bash
# The team over Zenoh's TLS links with mutual authentication: a certificate authority and a
# node certificate made here with openssl (subjectAltName localhost), a Zenoh configuration file
# naming them (`transport/link/tls`, `enable_mtls`), three `fgrcl node`s listening on
# `tls/localhost:PORT` and connecting to each other. Checks that the lockstep estimates equal
# the in-process run's, and that a node with a certificate of another authority is heard by no
# one and hears no one. Needs
# `cargo build --release -p fgrcl-app --features zenoh-tls` (or FGRCL=path/to/fgrcl built so).
#   bash bench/team_tls.sh [BASE_PORT]
# Exits 0 on equality, 1 on a difference, 77 when openssl is not available here.
set -euo pipefail
cd "$(dirname "$0")/.."
F=${FGRCL:-$PWD/target/release/fgrcl}
base=${1:-17900}
command -v openssl > /dev/null || { echo "openssl is not available here" >&2; exit 77; }
d=$(mktemp -d)
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$d"' EXIT
quiet() { "$@" > /dev/null 2>&1; }
quiet openssl req -x509 -newkey rsa:2048 -nodes -keyout "$d/ca.key" -out "$d/ca.pem" -days 2 -subj "/CN=fgrcl-ca"
quiet openssl req -newkey rsa:2048 -nodes -keyout "$d/node.key" -out "$d/node.csr" -subj "/CN=localhost"
printf 'subjectAltName=DNS:localhost\n' > "$d/ext.cnf"
quiet openssl x509 -req -in "$d/node.csr" -CA "$d/ca.pem" -CAkey "$d/ca.key" -CAcreateserial \
    -out "$d/node.pem" -days 2 -extfile "$d/ext.cnf"
config() { # CA, certificate, key
    cat <<JSON
{ transport: { link: { tls: {
    root_ca_certificate: "$1", enable_mtls: true,
    listen_certificate: "$2", listen_private_key: "$3",
    connect_certificate: "$2", connect_private_key: "$3",
} } } }
JSON
}
config "$d/ca.pem" "$d/node.pem" "$d/node.key" > "$d/tls.json5"
sets=(--set source.simulation.steps=60)
"$F" run "${sets[@]}" --out "$d/ref" > /dev/null
for r in 0 1 2; do
    connect=()
    for j in 0 1 2; do [ "$j" != "$r" ] && connect+=(--connect "tls/localhost:$((base + j))"); done
    "$F" node "${sets[@]}" --robot "$r" --listen "tls/localhost:$((base + r))" "${connect[@]}" \
        --zenoh-config "$d/tls.json5" --start-timeout 20 --peer-timeout 20 --out "$d/tls" \
        2> "$d/node$r.log" &
done
wait
python3 - "$d" <<'PY'
import json, sys
d = sys.argv[1]
same = all(open(f"{d}/tls/robot{r}_estimate.tum").read() == open(f"{d}/ref/runs/run/seed1/robot{r}_estimate.tum").read()
           for r in range(3))
got = [json.load(open(f"{d}/tls/robot{r}.json")) for r in range(3)]
print(f"3 nodes over TLS: estimates {'identical to' if same else 'DIFFERENT from'} the in-process run; "
      f"messages received {[g['track']['messages']['received'] for g in got]}, peer timeouts {[g['peer_timeouts'] for g in got]}")
sys.exit(0 if same and all(g["peer_timeouts"] == 0 for g in got) else 1)
PY
# A node with a certificate of another authority: no link is made, each goes on alone.
quiet openssl req -x509 -newkey rsa:2048 -nodes -keyout "$d/oca.key" -out "$d/oca.pem" -days 2 -subj "/CN=other-ca"
quiet openssl req -newkey rsa:2048 -nodes -keyout "$d/o.key" -out "$d/o.csr" -subj "/CN=localhost"
quiet openssl x509 -req -in "$d/o.csr" -CA "$d/oca.pem" -CAkey "$d/oca.key" -CAcreateserial \
    -out "$d/o.pem" -days 2 -extfile "$d/ext.cnf"
config "$d/oca.pem" "$d/o.pem" "$d/o.key" > "$d/other.json5"
"$F" node "${sets[@]}" --robot 0 --listen "tls/localhost:$((base + 5))" --connect "tls/localhost:$((base + 6))" \
    --zenoh-config "$d/tls.json5" --start-timeout 3 --peer-timeout 1 --out "$d/a" 2> /dev/null &
"$F" node "${sets[@]}" --robot 1 --listen "tls/localhost:$((base + 6))" --connect "tls/localhost:$((base + 5))" \
    --zenoh-config "$d/other.json5" --start-timeout 3 --peer-timeout 1 --out "$d/b" 2> /dev/null &
wait
python3 - "$d" <<'PY'
import json, sys
d = sys.argv[1]
a = json.load(open(f"{d}/a/robot0.json"))["track"]["messages"]["received"]
b = json.load(open(f"{d}/b/robot1.json"))["track"]["messages"]["received"]
print(f"two nodes of different authorities: messages received {a} and {b} (none expected)")
sys.exit(0 if a == 0 and b == 0 else 1)
PY
