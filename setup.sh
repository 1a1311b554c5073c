#!/usr/bin/env bash
# Sets up everything the project needs, from a clean clone, idempotently:
#  - the system libraries for headless rendering (EGL/Mesa) and for bpy, where missing
#    (Debian/Ubuntu, through apt-get; as root or with sudo);
#  - a Python 3.11 virtual environment in .venv with the project and its pinned
#    dependencies (pip install -e ".[dev]"), re-installed only when pyproject.toml changes.
# Usage: ./setup.sh            (then .venv/bin/chameleon --help)
set -euo pipefail
cd "$(dirname "$0")"

say() { printf 'setup: %s\n' "$*"; }

# --- system libraries ------------------------------------------------------------------
DEB_PACKAGES=(libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri libglx-mesa0 libgles2
  libx11-6 libxrender1 libxxf86vm1 libxfixes3 libxi6 libxkbcommon0 libsm6 libice6)
if command -v dpkg-query >/dev/null 2>&1; then
  missing=()
  for p in "${DEB_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if [ ${#missing[@]} -gt 0 ]; then
    say "installing system libraries: ${missing[*]}"
    SUDO=""
    [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    if [ -n "$SUDO" ] && ! command -v sudo >/dev/null 2>&1; then
      say "error: need root (or sudo) to install ${missing[*]}; run: apt-get install ${missing[*]}"
      exit 1
    fi
    export DEBIAN_FRONTEND=noninteractive
    $SUDO apt-get update -qq
    $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  fi
else
  say "not a Debian system: make sure EGL (Mesa) and libGL are installed"
fi

# --- Python environment ----------------------------------------------------------------
PY="${PYTHON:-}"
if [ -z "$PY" ]; then
  for c in python3.11 python3; do
    if command -v "$c" >/dev/null 2>&1 && "$c" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
      PY="$c"; break
    fi
  done
fi
if [ -z "$PY" ]; then
  say "error: Python 3.11 is required (bpy 5.0.1 supports exactly 3.11); set PYTHON=/path/to/python3.11"
  exit 1
fi
if [ ! -x .venv/bin/python ]; then
  say "creating .venv with $PY"
  "$PY" -m venv .venv
fi
stamp=.venv/.chameleon-installed
want="$(sha256sum pyproject.toml | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  say "installing the project and its dependencies into .venv (a minute or two the first time)"
  .venv/bin/python -m pip install -q --disable-pip-version-check -e ".[dev]" \
    2> >(grep -v "^WARNING: Location .* is ignored" >&2)
  echo "$want" > "$stamp"
fi
say "ready: .venv/bin/chameleon --help"
