#!/usr/bin/env bash
# The OpenAPI document's outside clients, against the real server: validates the
# served /api/openapi.json with openapi-spec-validator, checks it is the committed
# web/src/api/openapi.json (from which the web's types are generated), generates the
# Python client with openapi-python-client and drives one job through it
# (drive_job.py). The tools live in a venv under target/ (made on the first run,
# remade when requirements.txt changes). Exits non-zero when any step fails.
set -euo pipefail
cd "$(dirname "$0")/../.."
root=$(pwd)
here=tests/clients

venv=target/clients-venv
if [ ! -x "$venv/bin/python" ] || [ ! -f "$venv/.installed" ] || [ "$here/requirements.txt" -nt "$venv/.installed" ]; then
  echo "clients: installing $(tr '\n' ' ' <"$here/requirements.txt")into $venv" >&2
  rm -rf "$venv"
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check -r "$here/requirements.txt"
  touch "$venv/.installed"
fi
py="$venv/bin/python"

# LAB_BIN: the binary scripts/test.sh's cargo test just built (a separate cargo
# build resolves the diagnosis crate's features differently and builds it again).
if [ -n "${LAB_BIN:-}" ]; then
  bin="$LAB_BIN"
else
  cargo build --release -p server --bin cartpole-lab 2>&1 | grep -v '^\s*\(Compiling\|Finished\)' || true
  bin="$root/target/release/cartpole-lab"
fi
[ -x "$bin" ] || { echo "clients: $bin was not built" >&2; exit 1; }

work=$(mktemp -d /tmp/cartpole-clients.XXXXXX)
server_pid=""
cleanup() {
  if [ -n "$server_pid" ] && kill -0 "$server_pid" 2>/dev/null; then
    kill "$server_pid" 2>/dev/null || true
    wait "$server_pid" 2>/dev/null || true
  fi
  rm -rf "$work"
}
trap cleanup EXIT

name=nora password=nora-client-password
printf '%s' "$password" | "$bin" user add --role student --name "$name" --password-stdin --db "$work/lab.db" >/dev/null
"$bin" serve --db "$work/lab.db" --bind 127.0.0.1:0 --web-dir /nonexistent >"$work/out" 2>"$work/server.log" &
server_pid=$!
# The server's first line names its address ("listening on http://ADDR"); 30 s at most.
first=""
for _ in $(seq 1 150); do
  first=$(head -n 1 "$work/out")
  [ -n "$first" ] && break
  kill -0 "$server_pid" 2>/dev/null || break
  sleep 0.2
done
[ -n "$first" ] || { echo "clients: the server did not start:" >&2; cat "$work/server.log" >&2; exit 1; }
base=${first#listening on }
case "$base" in http://*) ;; *) echo "clients: unexpected first line: $first" >&2; exit 1 ;; esac

status=0
step() { # step NAME COMMAND...: run one check, report it, remember a failure
  local what=$1
  shift
  if "$@"; then echo "clients: $what: ok"; else echo "clients: $what: FAILED" >&2; status=1; fi
}

"$py" -c 'import sys, urllib.request; sys.stdout.buffer.write(urllib.request.urlopen(sys.argv[1]).read())' \
  "$base/api/openapi.json" >"$work/openapi.json"
step "openapi-spec-validator accepts the served document" "$venv/bin/openapi-spec-validator" "$work/openapi.json"
step "the served document is web/src/api/openapi.json" "$py" -c '
import json, sys
served, committed = (json.load(open(p)) for p in sys.argv[1:3])
sys.exit(0 if served == committed else "differs: UPDATE_OPENAPI=1 cargo test --release -p server --test it openapi_document")
' "$work/openapi.json" web/src/api/openapi.json
step "openapi-python-client generates the client" "$venv/bin/openapi-python-client" generate \
  --path "$work/openapi.json" --config "$here/python-client.yaml" --meta none \
  --output-path "$work/client/cartpole_lab_client"
step "one job through the Python client" env PYTHONPATH="$work/client" "$py" "$here/drive_job.py" "$base" "$name" "$password"

if [ "$status" != 0 ]; then
  echo "clients: FAILED; the server's log follows" >&2
  tail -n 40 "$work/server.log" >&2
fi
exit "$status"
