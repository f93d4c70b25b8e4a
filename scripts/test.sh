#!/usr/bin/env bash
# Run every test of the lab: the Rust unit and integration tests (the `ci` profile
# of Cargo.toml: release for the simulator, the diagnosis and their linear algebra,
# where several tests run thousands of simulated seconds, and little optimisation
# for the HTTP side, which halves a fresh clone's build); the web checks (the TypeScript
# types generated from the committed OpenAPI document are current, tsc, eslint,
# the vitest unit tests; scripts/web-build.sh installs Node.js and the packages
# when missing); the OpenAPI document's outside clients (tests/clients/run.sh:
# openapi-spec-validator on the served document, the generated Python client
# through one job); then the browser end-to-end tests in headless Chromium
# (scripts/e2e.sh installs Chromium when missing).
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TERM_PROGRESS_WHEN=never
cargo test --workspace --profile ci 2>&1
# The client and browser tests run the binary that cargo test built for the
# integration tests (the same features; no second build).
export LAB_BIN="$PWD/target/ci/cartpole-lab"
scripts/web-build.sh
(cd web && npm run --silent verify)
tests/clients/run.sh
./scripts/e2e.sh
