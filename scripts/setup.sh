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

# ONNX Runtime for the detector: Debian has no package, so take the shared library out of the
# PyPI `onnxruntime` wheel (CPU build; it needs only libc and libstdc++). The wheel is pinned by
# name, version, platform and SHA-256 per architecture and fetched with `pip download`, so the
# user's pip configuration (index, mirror, proxy) applies; nothing is downloaded when the library
# is already there. On a Jetson use NVIDIA's onnxruntime-gpu build instead and point
# `detector.onnxruntime_library` (or ORT_DYLIB_PATH) at it: see docs/jetson.md.
ort_version="1.32.0"
ort_dir="vendor/onnxruntime"
ort_lib="$ort_dir/libonnxruntime.so.$ort_version"
if [ ! -f "$ort_lib" ]; then
    case "$(uname -m)" in
        x86_64)
            ort_platform="manylinux_2_28_x86_64"
            ort_sha="5a34fc4dfeb5a7b4a74c95dcba1e773d722abda720b474edf1b0c419dc6d163d" ;;
        aarch64)
            ort_platform="manylinux_2_28_aarch64"
            ort_sha="2303372a85299b6757b0e11e1cbf13e410ddf7e10c37f4b37e99d1c90e7daf7c" ;;
        *)
            echo "setup: no pinned onnxruntime wheel for $(uname -m); set ORT_DYLIB_PATH to your own libonnxruntime.so" >&2
            exit 1 ;;
    esac
    echo "setup: fetching ONNX Runtime $ort_version (PyPI wheel, $ort_platform) into $ort_dir" >&2
    mkdir -p "$ort_dir"
    download_dir=$(mktemp -d "$ort_dir/download.XXXXXX")
    trap 'rm -rf "$download_dir"' EXIT
    python3 -m pip download --quiet --disable-pip-version-check --no-input \
        "onnxruntime==$ort_version" --no-deps --only-binary=:all: \
        --platform "$ort_platform" --python-version 3.11 --implementation cp --abi cp311 \
        -d "$download_dir" || {
        echo "setup: 'pip download onnxruntime==$ort_version' failed (python3 -m pip is needed; scripts/apt-packages.txt)" >&2
        exit 1
    }
    wheel="$download_dir/onnxruntime-$ort_version-cp311-cp311-$ort_platform.whl"
    if [ ! -f "$wheel" ] || ! echo "$ort_sha  $wheel" | sha256sum --check --status; then
        echo "setup: $wheel is missing or does not have the pinned SHA-256 $ort_sha; not using it" >&2
        exit 1
    fi
    unzip -q -o -j "$wheel" "onnxruntime/capi/libonnxruntime.so.$ort_version" -d "$ort_dir"
    rm -rf "$download_dir"
    trap - EXIT
    echo "setup: ONNX Runtime at $ort_lib" >&2
fi

# pymavlink (PyPI), pinned in scripts/requirements-pymavlink.txt, in a virtual environment of its
# own: the MAVLink backend's test plays the autopilot with it (plugins/ehc_mavlink/tests/), and
# finds it at vendor/pymavlink-venv/bin/python (or $EHC_PYTHON). Nothing is fetched when the
# venv already has the pinned version.
pymavlink_venv="vendor/pymavlink-venv"
pymavlink_want="$(grep -E '^pymavlink==' scripts/requirements-pymavlink.txt | cut -d= -f3)"
pymavlink_have="$("$pymavlink_venv/bin/python" -c 'import importlib.metadata as m; print(m.version("pymavlink"))' 2>/dev/null || true)"
if [ "$pymavlink_have" != "$pymavlink_want" ]; then
    echo "setup: installing pymavlink $pymavlink_want into $pymavlink_venv" >&2
    python3 -m venv "$pymavlink_venv" || {
        echo "setup: 'python3 -m venv' failed; install python3-venv (scripts/apt-packages.txt)" >&2
        exit 1
    }
    "$pymavlink_venv/bin/pip" install --quiet --disable-pip-version-check --no-input \
        -r scripts/requirements-pymavlink.txt
    "$pymavlink_venv/bin/python" -c 'import pymavlink.mavutil' || {
        echo "setup: pymavlink installed into $pymavlink_venv but does not import" >&2
        exit 1
    }
fi
