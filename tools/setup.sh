#!/usr/bin/env bash
# Idempotent project setup:
#   1. the OSMesa system library (Debian/Ubuntu package libosmesa6), for
#      pyrender's off-screen rendering (PYOPENGL_PLATFORM=osmesa);
#   2. uv (one on PATH if recent enough, else a private copy in .tools/uv);
#   3. .venv from uv.lock (runtime + dev dependencies, project editable).
# Safe to run again: each step is skipped or is a no-op when already done.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

UV_MIN_VERSION=0.9.0      # older uv may not read this uv.lock
UV_PIN_VERSION=0.13.15    # installed into .tools/uv when no usable uv on PATH

say() { printf '[setup] %s\n' "$*"; }
die() { printf '[setup] ERROR: %s\n' "$*" >&2; exit 1; }

# --- 1. OSMesa -------------------------------------------------------------
have_osmesa() {
    local ldc
    ldc="$(command -v ldconfig || echo /sbin/ldconfig)"
    if [ -x "$ldc" ] && "$ldc" -p 2>/dev/null | grep -q 'libOSMesa\.so'; then
        return 0
    fi
    compgen -G '/usr/lib/*/libOSMesa.so*' >/dev/null \
        || compgen -G '/usr/lib/libOSMesa.so*' >/dev/null \
        || compgen -G '/usr/lib64/libOSMesa.so*' >/dev/null
}

if have_osmesa; then
    say "OSMesa: found"
elif [ "$(id -u)" -eq 0 ]; then
    command -v apt-get >/dev/null \
        || die "libOSMesa not found and apt-get is not available; install the OSMesa library (Debian/Ubuntu package: libosmesa6)"
    say "OSMesa: not found; installing libosmesa6 with apt-get"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends libosmesa6 >/dev/null
    have_osmesa || die "libosmesa6 installed but libOSMesa still not found"
    say "OSMesa: installed"
else
    die "the OSMesa library (libOSMesa.so) is missing. Install it as root, e.g.
    sudo apt-get install -y --no-install-recommends libosmesa6   (Debian/Ubuntu package: libosmesa6)
then run this script again."
fi

# --- 2. uv -------------------------------------------------------------------
version_ge() {  # version_ge A B  ->  A >= B
    [ "$(printf '%s\n%s\n' "$2" "$1" | sort -V | head -n1)" = "$2" ]
}

UV=""
if [ -x "$ROOT/.tools/uv/bin/uv" ]; then
    UV="$ROOT/.tools/uv/bin/uv"
elif command -v uv >/dev/null; then
    v="$(uv --version 2>/dev/null | awk '{print $2}')"
    if [ -n "$v" ] && version_ge "$v" "$UV_MIN_VERSION"; then
        UV="$(command -v uv)"
    else
        say "uv on PATH is ${v:-unknown}, older than $UV_MIN_VERSION; using a private copy"
    fi
fi
if [ -z "$UV" ]; then
    say "uv: installing uv==$UV_PIN_VERSION into .tools/uv"
    command -v python3 >/dev/null || die "python3 not found (need Python >= 3.11)"
    rm -rf "$ROOT/.tools/uv"
    python3 -m venv "$ROOT/.tools/uv" \
        || die "python3 -m venv failed (on Debian/Ubuntu system Python: apt-get install python3-venv)"
    "$ROOT/.tools/uv/bin/python" -m pip install -q --disable-pip-version-check "uv==$UV_PIN_VERSION"
    UV="$ROOT/.tools/uv/bin/uv"
fi
say "uv: $("$UV" --version) ($UV)"

# --- 3. .venv from uv.lock -------------------------------------------------
[ -f uv.lock ] || die "uv.lock is missing; run 'uv lock' and commit it"
export UV_PYTHON_DOWNLOADS=never
export UV_PROJECT_ENVIRONMENT="$ROOT/.venv"
unset VIRTUAL_ENV
say "venv: uv sync --frozen --python python3 -> .venv"
"$UV" sync --frozen --python python3
say "done"
