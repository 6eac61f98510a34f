#!/usr/bin/env bash
# Tools for the browser demo (idempotent; quick when everything is there):
#   - Node.js + npm from Debian, if missing
#   - the page's npm packages (vite, leaflet, playwright-core) via `npm ci`, if missing or stale
#   - with --browser: Debian's chromium for the end-to-end test, if missing
set -euo pipefail
cd "$(dirname "$0")/.."

apt_install() {
  local sudo=""
  [ "$(id -u)" = 0 ] || sudo="sudo"
  $sudo apt-get update -qq || true
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "$@"
}

if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  echo "web-setup: installing nodejs + npm from Debian"
  apt_install nodejs npm
fi
major="$(node -p 'process.versions.node.split(".")[0]')"
if [ "$major" -lt 18 ]; then
  echo "web-setup: Node $(node --version) is too old (Vite needs >= 18)" >&2
  exit 1
fi

# `npm ci` when node_modules is missing or older than the lock file — unless it is a link to
# another checkout's packages (a git worktree): `npm ci` would empty that checkout's folder.
if [ -L node_modules ]; then
  echo "web-setup: node_modules is a link ($(readlink node_modules)): left as it is"
elif [ ! -f node_modules/.package-lock.json ] || [ package-lock.json -nt node_modules/.package-lock.json ]; then
  echo "web-setup: npm ci"
  npm ci --no-audit --no-fund --loglevel=error
fi

if [ "${1:-}" = "--browser" ] && [ ! -x /usr/bin/chromium ]; then
  echo "web-setup: installing chromium from Debian"
  apt_install chromium
fi
