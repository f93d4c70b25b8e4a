#!/usr/bin/env bash
# End-to-end tests of the web UI in Debian's headless Chromium against the
# real server: builds the web and the server (release), starts the server on
# a free loopback port with a fresh database, creates the accounts, runs the
# Playwright tests (node --test), saves screenshots to tests/e2e/screenshots/,
# stops the server. Exits non-zero when a test fails.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
export DEBIAN_FRONTEND=noninteractive CARGO_TERM_PROGRESS_WHEN=never

apt_updated=0
need() { # need PACKAGE: apt-get install it (one apt-get update per run)
  if [ "$apt_updated" = 0 ]; then apt-get update -qq; apt_updated=1; fi
  apt-get install -y -qq "$@" >/dev/null
}
[ -x /usr/bin/chromium ] || { echo "e2e: installing chromium (apt-get)" >&2; need chromium; }
command -v node >/dev/null 2>&1 && command -v npm >/dev/null 2>&1 || { echo "e2e: installing nodejs and npm (apt-get)" >&2; need nodejs npm; }

scripts/web-build.sh
# LAB_BIN: the binary scripts/test.sh's cargo test just built (a separate cargo
# build resolves the diagnosis crate's features differently and builds it again).
if [ -n "${LAB_BIN:-}" ]; then
  bin="$LAB_BIN"
else
  cargo build --release -p server --bin cartpole-lab 2>&1 | grep -v '^\s*\(Compiling\|Finished\)' || true
  bin="$root/target/release/cartpole-lab"
fi
[ -x "$bin" ] || { echo "e2e: $bin was not built" >&2; exit 1; }

(
  cd tests/e2e
  stamp=node_modules/.package-lock.json
  if [ ! -f "$stamp" ] || [ package-lock.json -nt "$stamp" ]; then npm ci --no-audit --no-fund --loglevel=error; fi
)

work=$(mktemp -d /tmp/cartpole-e2e.XXXXXX)
db="$work/lab.db"
server_pid=""
lms_pid=""
cleanup() {
  if [ -n "$lms_pid" ] && kill -0 "$lms_pid" 2>/dev/null; then
    kill "$lms_pid" 2>/dev/null || true
    wait "$lms_pid" 2>/dev/null || true
  fi
  if [ -n "$server_pid" ] && kill -0 "$server_pid" 2>/dev/null; then
    kill "$server_pid" 2>/dev/null || true
    wait "$server_pid" 2>/dev/null || true
  fi
  rm -rf "$work"
}
trap cleanup EXIT

port=$(node -e "const s=require('net').createServer();s.listen(0,'127.0.0.1',()=>{console.log(s.address().port);s.close()})")
url="http://127.0.0.1:$port"

export STUDENT_NAME=alice STUDENT_PASSWORD=alice-e2e-password
export INSTRUCTOR_NAME=carol INSTRUCTOR_PASSWORD=carol-e2e-password
printf '%s' "$INSTRUCTOR_PASSWORD" | "$bin" user add --role instructor --name "$INSTRUCTOR_NAME" --password-stdin --db "$db" >/dev/null
printf '%s' "$STUDENT_PASSWORD" | "$bin" user add --role student --name "$STUDENT_NAME" --password-stdin --db "$db" >/dev/null

# Two simulated rigs: sim-1 is its declared model, sim-2's plant conceals an
# effect its model leaves out (the diagnosis test must find it).
export SIM_EFFECT_RIG=sim-2 SIM_EFFECT=force_gain_error:gain=0.8
"$bin" serve --db "$db" --bind "127.0.0.1:$port" --sim-rigs 2 --sim-effect "$SIM_EFFECT_RIG/$SIM_EFFECT" >"$work/server.log" 2>&1 &
server_pid=$!
# Wait (at most 30 s) until it answers HTTP.
for _ in $(seq 1 150); do
  if node -e "fetch('$url/api/me').then(r=>process.exit(r.status>0?0:1),()=>process.exit(1))" 2>/dev/null; then break; fi
  kill -0 "$server_pid" 2>/dev/null || { echo "e2e: the server exited:" >&2; cat "$work/server.log" >&2; exit 1; }
  sleep 0.2
done

# The test LMS for the LTI launch in an iframe (tests/e2e/lti.test.mjs): on
# `localhost`, another site than the lab's 127.0.0.1; registered with the CLI.
lms_py=$(tests/lti/venv.sh)
"$lms_py" tests/lti/lms.py --tool "$url" >"$work/lms.out" 2>"$work/lms.log" &
lms_pid=$!
lms=""
for _ in $(seq 1 150); do
  lms=$(head -n 1 "$work/lms.out" 2>/dev/null | sed -n 's/^listening on //p')
  [ -n "$lms" ] && break
  kill -0 "$lms_pid" 2>/dev/null || { echo "e2e: the test LMS exited:" >&2; cat "$work/lms.log" >&2; exit 1; }
  sleep 0.2
done
[ -n "$lms" ] || { echo "e2e: the test LMS did not start" >&2; exit 1; }
"$bin" lti add-platform --db "$db" --issuer "$lms" --client-id cartpole-lab --deployment-id deployment-1 \
  --auth-url "$lms/authorize" --token-url "$lms/token" --jwks-url "$lms/jwks" >/dev/null

mkdir -p tests/e2e/screenshots
status=0
(
  cd tests/e2e
  LAB_URL="$url" LMS_URL="$lms" SCREENSHOTS="$root/tests/e2e/screenshots" node --test lab.test.mjs lti.test.mjs
) || status=$?
if [ "$status" != 0 ]; then
  echo "e2e: FAILED; the server's log follows" >&2
  tail -n 60 "$work/server.log" >&2
fi
echo "e2e: screenshots in tests/e2e/screenshots/"
exit "$status"
