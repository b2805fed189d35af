#!/usr/bin/env bash
# Build the peer programs in ../shared/peers/ and time the damped chain beside them into
# reports/peers/ (not part of the main job or of CI: it builds two more ODE libraries, minutes).
# Usage: scripts/peers.sh [extra options of the `peers` binary, e.g. --ns 100,1000 --repeats 5]
set -euo pipefail
cd "$(dirname "$0")/.."
peers=${PEERS_DIR:-../shared/peers}
target=${PEER_TARGET:-$PWD/target/peers}
[ -d "$peers" ] || { echo "no peer programs at $peers (set PEERS_DIR)"; exit 2; }
if ! dpkg -s libsuitesparse-dev libmumps-seq-dev >/dev/null 2>&1; then
  echo "russell_ode needs: apt-get install -y libopenblas-dev liblapacke-dev libsuitesparse-dev libmumps-seq-dev"
fi
(cd "$peers/diffsol_chain3d" && CARGO_TARGET_DIR=$target cargo build --release)
args=(--diffsol "$target/release/diffsol_chain3d")
if (cd "$peers/russell_chain3d" && CARGO_TARGET_DIR=$target cargo build --release); then
  args+=(--russell "$target/release/russell_chain3d")
else
  echo "russell_chain3d did not build: timing without it"
fi
cargo run --release --bin peers -- "${args[@]}" "$@"
