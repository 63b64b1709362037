#!/usr/bin/env bash
# Installs the system libraries headless MuJoCo rendering needs (Mesa EGL, GL and GBM)
# only when they are missing.
set -euo pipefail
need=()
ldconfig -p | grep -q 'libEGL.so.1' || need+=(libegl1 libegl-mesa0)
ldconfig -p | grep -q 'libGL.so.1' || need+=(libgl1 libglx-mesa0)
ldconfig -p | grep -q 'libgbm.so.1' || need+=(libgbm1)
if [ ${#need[@]} -eq 0 ]; then
  exit 0
fi
if [ "$(id -u)" -ne 0 ] && ! command -v sudo >/dev/null; then
  echo "pps-bt: missing system packages ${need[*]}; install them as root (apt-get install ${need[*]})" >&2
  exit 1
fi
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO=sudo
echo "pps-bt: installing ${need[*]} for headless rendering"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${need[@]}" libgl1-mesa-dri >/dev/null
