#!/usr/bin/env bash
# The API docs as a person sees them with no internet: `fpca serve` on a scratch store (no default build, no Zenoh,
# no live stream), then headless Chromium with every non-loopback request sent to a dead proxy (127.0.0.1:9), so a
# CDN asset would fail to load. Writes docs/img/api_docs_offline.png (or the path given).
# Also docs/img/api_docs_offline_plan.png: the plan operation opened (its example request and response).
# Usage: tools/docs_screenshot.sh [OUT.png]   (run from the project root; needs Debian's `chromium`)
set -euo pipefail
out=${1:-docs/img/api_docs_offline.png}
python=${PYTHON:-.venv/bin/python}
tmp=$(mktemp -d)
port=$("$python" -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
FPCA_HOME=$tmp/home FPCA_PORT=$port FPCA_BUILD_DEFAULT=false FPCA_ZENOH_LISTEN=none FPCA_RERUN_LIVE=none \
  setsid "$python" -m service.cli serve > "$tmp/serve.log" 2>&1 &
server=$!
trap 'kill -- -$server 2>/dev/null || true; rm -rf "$tmp"' EXIT
for _ in $(seq 120); do curl -sf "http://127.0.0.1:$port/v1/health" > /dev/null && break; sleep 0.5; done
shoot() {  # URL, PNG, height
  chromium --headless --no-sandbox --disable-gpu --user-data-dir="$tmp/profile" --proxy-server=127.0.0.1:9 \
    --window-size=1400,"$3" --virtual-time-budget=20000 --hide-scrollbars --screenshot="$2" "$1" 2>> "$tmp/chromium.log"
  echo "wrote $2 ($(stat -c %s "$2") bytes)"
}
shoot "http://127.0.0.1:$port/docs" "$out" 1800
shoot "http://127.0.0.1:$port/docs#/kernel%20sets/plan_v1_kernel_sets__name__versions__version__plan_post" \
  "${out%.png}_plan.png" 2600
