#!/usr/bin/env bash
# Install Debian's headless Chromium for the app's end-to-end test (tests/test_app_e2e.py).
# Idempotent: a no-op when /usr/bin/chromium exists. Playwright drives this browser through
# executable_path; `playwright install` (which downloads browsers) is never used.
set -euo pipefail
if [ -x /usr/bin/chromium ]; then
    exit 0
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null 2>&1; then
        SUDO="sudo"
    else
        echo "install_browser.sh: /usr/bin/chromium is missing and this is not root;" \
             "run as root: apt-get update && apt-get install -y chromium chromium-driver" >&2
        exit 1
    fi
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update
$SUDO apt-get install -y chromium chromium-driver
test -x /usr/bin/chromium
