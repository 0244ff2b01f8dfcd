#!/usr/bin/env bash
# The one command that runs every test of the project on a fresh machine:
#   scripts/check.sh
# It installs what it needs (the embedded target, rustfmt, clippy, a Python venv with the
# test packages), then runs the gate: format, lints, the fuzz targets compiled, Rust tests,
# docs, the no_std crates built for the embedded target, and the Python tests.
set -euo pipefail
cd "$(dirname "$0")/.."

# Crates that must build without std for the Cortex-M target (see docs/ARCHITECTURE.md).
NO_STD_CRATES=(kraken-rng kraken-dynamics kraken-hal kraken-control)
EMBEDDED_TARGET=thumbv7em-none-eabihf

step() { printf '\n==> %s\n' "$*"; }

step "toolchain"
if command -v rustup >/dev/null 2>&1; then
  rustup component add rustfmt clippy >/dev/null 2>&1 || true
  rustup target list --installed | grep -qx "$EMBEDDED_TARGET" || rustup target add "$EMBEDDED_TARGET"
fi
cargo --version

step "cargo fmt --all --check"
cargo fmt --all --check

step "cargo clippy --workspace --all-targets -- -D warnings"
cargo clippy --workspace --all-targets --locked -- -D warnings

step "fuzz targets compile (cargo check of fuzz/; running them is scripts/fuzz.sh)"
cargo check --manifest-path fuzz/Cargo.toml --bins --locked

step "cargo test --workspace"
cargo test --workspace --locked

step "cargo doc (warnings denied)"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked

step "no_std crates for $EMBEDDED_TARGET"
for crate in "${NO_STD_CRATES[@]}"; do
  cargo build -p "$crate" --no-default-features --target "$EMBEDDED_TARGET" --release --locked
done

step "python tests (pytest, warnings are errors)"
# A virtual environment inside target/ keeps the system Python clean and is reused.
venv=target/pyenv
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r python/requirements-test.txt
# The extension module: maturin (from PyPI, build isolation) builds python/ alone in release
# into this workspace's target/, so a warm target makes it quick.
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check ./python
"$venv/bin/python" -m pytest python/tests -q -W error

step "all checks passed"
