#!/usr/bin/env bash
# Installs the system packages terraplan's build needs, when they are missing (Debian, as root):
# cmake and a C++ compiler for HiGHS, libclang for bindgen, fontconfig/freetype and a font for
# the plots. Idempotent and quiet when everything is there.
set -euo pipefail
need=()
command -v cmake >/dev/null 2>&1 || need+=(cmake)
command -v g++ >/dev/null 2>&1 || need+=(g++)
command -v pkg-config >/dev/null 2>&1 || need+=(pkg-config)
ls /usr/lib/llvm-*/lib/libclang.so* >/dev/null 2>&1 || ls /usr/lib/x86_64-linux-gnu/libclang*.so* >/dev/null 2>&1 || need+=(libclang-dev)
[ -e /usr/include/fontconfig/fontconfig.h ] || need+=(libfontconfig1-dev)
[ -e /usr/include/freetype2/ft2build.h ] || need+=(libfreetype6-dev)
fc-list 2>/dev/null | grep -qi dejavu || need+=(fonts-dejavu-core)
if [ ${#need[@]} -gt 0 ]; then
  echo "setup: installing ${need[*]}" >&2
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}" >/dev/null
fi
