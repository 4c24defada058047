#!/usr/bin/env bash
# Test-only tools outside PyPI: the Khronos glTF validator and three.js (npm), headless Chromium (apt).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -f tests/js/package.json ] && [ ! -d tests/js/node_modules ]; then
  (cd tests/js && npm install --no-audit --no-fund --silent)
fi
if ! command -v chromium >/dev/null 2>&1; then
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
fi
