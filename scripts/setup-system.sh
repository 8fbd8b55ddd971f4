#!/usr/bin/env bash
# Installs the system packages terraplan's build and tests need, when they are missing (Debian, as
# root): cmake and a C++ compiler for HiGHS, libclang for bindgen, GDAL/PROJ (with PROJ's datum
# grids) for rasters and coordinates, fontconfig/freetype and a font for the plots, xmllint for the
# KML schema test. Idempotent and quiet when everything is there.
#
# Every check looks for the file the build actually loads, not for a look-alike: bindgen (clang-sys)
# opens `libclang.so` or `libclang-N.so*`, never `libclang-cpp.so.N` (the C++ interface library that
# base images ship), so that one does not count.
#
# Testable: TERRAPLAN_SETUP_ROOT=DIR checks a tree under DIR instead of /, and
# TERRAPLAN_SETUP_DRY_RUN=1 prints the packages that would be installed (one line,
# "setup: would install …") and installs nothing. tests/setup_detection.rs runs both.
set -euo pipefail
root="${TERRAPLAN_SETUP_ROOT:-}"
dry="${TERRAPLAN_SETUP_DRY_RUN:-0}"

# any FILE… exists (globs expanded under the root)
have() {
  local pattern f
  for pattern in "$@"; do
    for f in $root$pattern; do
      [ -e "$f" ] && return 0
    done
  done
  return 1
}

need=()
have /usr/bin/cmake || need+=(cmake)
have /usr/bin/g++ || need+=(g++)
have /usr/bin/pkg-config || need+=(pkg-config)
have '/usr/lib/llvm-*/lib/libclang.so' '/usr/lib/llvm-*/lib/libclang-[0-9]*.so*' \
  '/usr/lib/llvm-*/lib/libclang.so.[0-9]*' '/usr/lib/*-linux-gnu/libclang-[0-9]*.so*' \
  '/usr/lib/*-linux-gnu/libclang.so*' || need+=(libclang-dev)
have /usr/bin/gdal-config && have /usr/include/gdal/gdal.h || need+=(libgdal-dev)
# PROJ's datum grids (NAD and geoid shifts); without them PROJ silently uses a ballpark transform
have /usr/share/proj/egm96_15.gtx || need+=(proj-data)
have /usr/include/fontconfig/fontconfig.h || need+=(libfontconfig1-dev)
have /usr/include/freetype2/ft2build.h || need+=(libfreetype6-dev)
have '/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf' || need+=(fonts-dejavu-core)
have /usr/bin/xmllint || need+=(libxml2-utils)

if [ ${#need[@]} -gt 0 ]; then
  if [ "$dry" = 1 ]; then
    echo "setup: would install ${need[*]}"
    exit 0
  fi
  echo "setup: installing ${need[*]}" >&2
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
elif [ "$dry" = 1 ]; then
  echo "setup: nothing to install"
fi
