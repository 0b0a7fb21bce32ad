#!/usr/bin/env bash
# Installs the Debian packages the pipeline needs, only those missing; fast when all are present.
#   runtime: libusb-1.0-0 (open3d)
#   test:    + gdal-bin (ogrinfo/ogr2ogr, GDAL 3.6), qgis + python3-qgis (headless QGIS 3.22), used by the client tests
set -euo pipefail
set_name=${1:-runtime}
pkgs=(libusb-1.0-0)
if [ "$set_name" = test ]; then
  pkgs+=(gdal-bin qgis python3-qgis)
fi
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
if ! command -v apt-get >/dev/null 2>&1; then
  echo "system-deps: missing ${missing[*]} and apt-get is not available; install them with your package manager" >&2
  exit 1
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then SUDO="sudo"; else
    echo "system-deps: missing ${missing[*]}; run as root: apt-get install -y ${missing[*]}" >&2; exit 1
  fi
fi
echo "system-deps: installing ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
if ! $SUDO apt-get install -y --no-install-recommends "${missing[@]}" >/tmp/orchard-apt.log 2>&1; then
  $SUDO apt-get update >>/tmp/orchard-apt.log 2>&1
  $SUDO apt-get install -y --no-install-recommends "${missing[@]}" >>/tmp/orchard-apt.log 2>&1 || {
    tail -20 /tmp/orchard-apt.log >&2; exit 1; }
fi
