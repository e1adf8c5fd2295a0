#!/usr/bin/env bash
# The test suite: every crate's unit and integration tests (release build, so the MILP, the
# trainer and the simulator run at speed), then the Cortex-M4F firmware under QEMU.
set -euo pipefail
cd "$(dirname "$0")"
./setup.sh
cargo test --workspace --release "$@"
bash firmware/ci.sh
