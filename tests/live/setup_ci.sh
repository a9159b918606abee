#!/usr/bin/env bash
# Idempotent setup for the live tests: the mosquitto broker, Debian's Chromium, and the
# browser driver (playwright-core, from tests/live/browser/package-lock.json).
#   bash tests/live/setup_ci.sh
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
need=()
command -v mosquitto >/dev/null 2>&1 || [ -x /usr/sbin/mosquitto ] || need+=(mosquitto)
command -v chromium >/dev/null 2>&1 || need+=(chromium)
command -v npm >/dev/null 2>&1 || need+=(nodejs npm)
if [ ${#need[@]} -gt 0 ]; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -q >/dev/null
  apt-get install -y -q --no-install-recommends "${need[@]}" >/dev/null
fi
# A broker the package may have started on 0.0.0.0:1883 is not needed: the tests start their own on 127.0.0.1.
if [ ! -d "$here/browser/node_modules/playwright-core" ]; then
  (cd "$here/browser" && npm ci --no-audit --no-fund --silent)
fi
echo "live test setup: mosquitto $(command -v mosquitto || echo /usr/sbin/mosquitto), chromium $(command -v chromium), playwright-core $(node -p "require('$here/browser/node_modules/playwright-core/package.json').version")"
