#!/usr/bin/env bash
# Regenerate the offline data of the sqlx query macros, `server/.sqlx/query-*.json`
# (one file per checked query, committed: a build needs no database). A fresh
# SQLite file gets the schema of `migrations/`, the stale files are removed, and
# `cargo check` runs the macros online against that file, which write a file for
# every query the code still holds. Needs `sqlite3` (or `python3`); not sqlx-cli.
# `server/tests/it/sqlx_offline.rs` fails when the committed data is not current.
set -euo pipefail
cd "$(dirname "$0")/.."
out="$PWD/server/.sqlx"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
db="$tmp/schema.db"
for m in migrations/*.sql; do
    if command -v sqlite3 >/dev/null; then
        sqlite3 -bail "$db" <"$m"
    else
        python3 -c 'import sqlite3, sys; c = sqlite3.connect(sys.argv[1]); c.executescript(open(sys.argv[2]).read()); c.commit()' "$db" "$m"
    fi
done
mkdir -p "$out"
rm -f "$out"/query-*.json
# The macros run only when their crate is compiled again.
touch server/src/lib.rs
SQLX_OFFLINE=false DATABASE_URL="sqlite://$db" SQLX_OFFLINE_DIR="$out" \
    cargo check -p server --all-targets "$@"
echo "$(ls "$out"/query-*.json 2>/dev/null | wc -l) queries in server/.sqlx"
