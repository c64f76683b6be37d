#!/usr/bin/env bash
# Installs the system packages rollmap needs that a fresh Debian machine lacks:
# Mesa's software Vulkan driver (lavapipe) and the Vulkan loader, the software
# GPU adapter used by the tests and by machines without a GPU.
set -euo pipefail
need=()
for pkg in mesa-vulkan-drivers libvulkan1; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if [ ${#need[@]} -eq 0 ]; then
  exit 0
fi
echo "setup-system: installing ${need[*]}" >&2
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
