#!/usr/bin/env bash
# Find or provide the Chromium the browser tests drive (tests/e2e/conftest.py reads
# CLAB_CHROMIUM) and print its path. In order: $CLAB_CHROMIUM, Debian's chromium, an apt
# install when root, Playwright's own build; else say which command installs one, exit 1.
# CLAB_BROWSER_CANDIDATES (space-separated paths) and CLAB_BROWSER_NO_INSTALL=1 exist for
# tests of this script.
set -uo pipefail
PY=${1:-.venv/bin/python}
candidates=${CLAB_BROWSER_CANDIDATES-/usr/bin/chromium /usr/bin/chromium-browser}

found() { echo "$1"; exit 0; }

if [ -n "${CLAB_CHROMIUM:-}" ]; then
  [ -x "$CLAB_CHROMIUM" ] && found "$CLAB_CHROMIUM"
  echo "ensure_browser: CLAB_CHROMIUM=$CLAB_CHROMIUM is not an executable; looking elsewhere" >&2
fi
for c in $candidates; do [ -x "$c" ] && found "$c"; done

if [ "${CLAB_BROWSER_NO_INSTALL:-0}" != 1 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "ensure_browser: installing Debian's chromium: apt-get install -y chromium" >&2
    if DEBIAN_FRONTEND=noninteractive apt-get install -y chromium >&2 \
      || { apt-get update >&2 && DEBIAN_FRONTEND=noninteractive apt-get install -y chromium >&2; }; then
      for c in $candidates; do [ -x "$c" ] && found "$c"; done
    fi
  fi
  if [ -x "$PY" ]; then
    echo "ensure_browser: trying Playwright's own: $PY -m playwright install chromium" >&2
    if "$PY" -m playwright install chromium >&2; then
      path=$("$PY" -c 'from playwright.sync_api import sync_playwright
with sync_playwright() as p: print(p.chromium.executable_path)' 2>/dev/null)
      [ -n "$path" ] && [ -x "$path" ] && found "$path"
    fi
  fi
fi

cat >&2 <<MSG
ensure_browser: no Chromium for the browser tests (tests/e2e). Install one with
    sudo apt-get install -y chromium            # Debian/Ubuntu: /usr/bin/chromium
or  $PY -m playwright install chromium     # Playwright's own build
or point CLAB_CHROMIUM at a Chromium binary.
MSG
exit 1
