#!/usr/bin/env bash
# Installs the Debian 12 packages pi2rh builds and plots with, when any is missing.
set -euo pipefail
pkgs=(build-essential cmake ninja-build pkg-config libeigen3-dev libboost-dev doctest-dev
      libyaml-cpp-dev libcli11-dev libusb-1.0-0-dev python3-matplotlib python3-numpy
      clang-16 libclang-rt-16-dev)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "pi2rh: installing ${missing[*]}" >&2
  sudo=""
  [[ $(id -u) -eq 0 ]] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
