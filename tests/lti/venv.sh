#!/usr/bin/env bash
# Make (or reuse) the venv of the LTI test platform under target/ and print its
# python: made on the first run, remade when requirements.txt changes (as
# tests/clients/run.sh does). The Rust LTI tests call this.
set -euo pipefail
cd "$(dirname "$0")/../.."
here=tests/lti
venv=target/lti-venv
mkdir -p target
# Tests run in parallel: one makes the venv, the others wait for it.
exec 9>target/lti-venv.lock
flock 9
if [ ! -x "$venv/bin/python" ] || [ ! -f "$venv/.installed" ] || [ "$here/requirements.txt" -nt "$venv/.installed" ]; then
  echo "lti: installing $(grep -v '^#' "$here/requirements.txt" | tr '\n' ' ')into $venv" >&2
  rm -rf "$venv"
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check -r "$here/requirements.txt" >&2
  touch "$venv/.installed"
fi
echo "$PWD/$venv/bin/python"
