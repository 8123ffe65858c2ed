#!/usr/bin/env bash
# Installs what ehc needs and is missing on a Debian 12 machine; does nothing when all is there.
# - Debian packages listed in scripts/apt-packages.txt (apt-get, as root or through sudo).
# - Checks the Rust toolchain (rustc >= 1.95; Debian's own rustc is too old, use rustup).
set -euo pipefail
cd "$(dirname "$0")/.."

need_rust="1.95"
if ! command -v cargo >/dev/null 2>&1; then
    echo "setup: cargo not found. Install Rust $need_rust or newer (https://rustup.rs), then rerun." >&2
    exit 1
fi
have_rust=$(rustc --version | awk '{print $2}')
if [ "$(printf '%s\n%s\n' "$need_rust" "$have_rust" | sort -V | head -n1)" != "$need_rust" ]; then
    echo "setup: rustc $have_rust is older than $need_rust; run 'rustup update'." >&2
    exit 1
fi

missing=()
while read -r pkg _; do
    case "$pkg" in ""|\#*) continue ;; esac
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
done < scripts/apt-packages.txt
if [ ${#missing[@]} -gt 0 ]; then
    echo "setup: installing Debian packages: ${missing[*]}" >&2
    sudo_cmd=""
    [ "$(id -u)" -eq 0 ] || sudo_cmd="sudo"
    $sudo_cmd apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y --no-install-recommends "${missing[@]}"
fi
