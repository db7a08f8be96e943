#!/usr/bin/env bash
# Creates .venv with the pinned dependencies and lefo installed in editable mode.
# Usage: scripts/setup.sh [--browser]   (--browser also installs Debian's headless Chromium for the report test)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null 2>&1 || PY=python3
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
stamp=.venv/.lefo-requirements
# free space, in MiB, on the file system holding $1
free_mib() { df -Pk "$1" | awk 'NR == 2 { print int($4 / 1024) }'; }
# stops with a clear message, before pip starts, where a disk cannot hold the install
need_space() {
    local dir=$1 need=$2 what=$3 have
    have=$(free_mib "$dir")
    if [ "$have" -lt "$need" ]; then
        echo "scripts/setup.sh: $what needs about $need MiB free on the disk holding $dir; $have MiB are free." >&2
        echo "  Free space there (or point TMPDIR at a disk with room) and rerun; nothing was installed." >&2
        exit 2
    fi
}
if [ ! -f "$stamp" ] || ! cmp -s requirements.txt "$stamp"; then
    # the venv holds about 2.2 GiB once installed; pip unpacks downloads under TMPDIR
    need_space .venv 2600 "installing requirements.txt into .venv"
    need_space "${TMPDIR:-/tmp}" 800 "pip's temporary files for requirements.txt"
    # no wheel cache: it would hold a second copy of every download (torch alone is 190 MB)
    .venv/bin/pip install --quiet --disable-pip-version-check --no-cache-dir -r requirements.txt
    cp requirements.txt "$stamp"
fi
.venv/bin/pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e . >/dev/null
if [ "${1:-}" = "--browser" ] && ! command -v chromium >/dev/null 2>&1; then
    if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
        echo "installing Debian's chromium for the report's browser test" >&2
        (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
            || echo "warning: could not install chromium; the browser test will be skipped" >&2
    fi
fi
