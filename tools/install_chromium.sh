#!/usr/bin/env bash
# Install Debian's chromium for the viewer's browser tests (tests/bodycorr/test_viewer.py), if missing.
# Needs root (CI runs as root). WebGL runs in software (SwiftShader), so no GPU is needed.
set -euo pipefail
if command -v chromium >/dev/null 2>&1; then
  echo "chromium present: $(chromium --version 2>/dev/null || true)"
  exit 0
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -q
apt-get install -y -q --no-install-recommends chromium
chromium --version
