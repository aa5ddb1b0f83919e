#!/usr/bin/env bash
# Make sure the system libraries the Python wheels link against are present.
# Open3D needs libusb-1.0 (Debian/Ubuntu package libusb-1.0-0). As root we install it;
# otherwise we print the exact command and fail, since Open3D cannot load without it.
set -euo pipefail
python=${1:-python3}
if "$python" -c "import open3d" >/dev/null 2>&1; then
  exit 0
fi
if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
  echo "Open3D cannot load its system libraries; installing libusb-1.0-0 (apt-get) ..."
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq >/dev/null
  apt-get install -y -qq libusb-1.0-0 >/dev/null
  if "$python" -c "import open3d" >/dev/null 2>&1; then
    exit 0
  fi
  echo "Open3D still fails to import after installing libusb-1.0-0:" >&2
  "$python" -c "import open3d" 2>&1 | tail -n 1 >&2
  exit 1
fi
echo "Open3D cannot load: $("$python" -c 'import open3d' 2>&1 | tail -n 1)" >&2
echo "Install the system library it needs, then re-run:" >&2
echo "    sudo apt-get install libusb-1.0-0      # Debian/Ubuntu" >&2
echo "    sudo dnf install libusb1               # Fedora/RHEL" >&2
exit 1
