#!/usr/bin/env bash
# The Debian packages the board firmware and its emulated board need: the AVR toolchain
# (gcc-avr, avr-libc), simavr with its library and parts (simavr, libsimavr-dev, libelf-dev)
# and avrdude for flashing; gcc and linux-libc-dev build python-evdev (the gamepad tests). Run as root (or through sudo); does nothing when all are there.
set -euo pipefail
PACKAGES=(gcc-avr avr-libc simavr libsimavr-dev libelf-dev avrdude make gcc linux-libc-dev)
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "debian-packages: all present (${PACKAGES[*]})"
  exit 0
fi
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
echo "debian-packages: installing ${missing[*]}"
$SUDO apt-get update -q
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
