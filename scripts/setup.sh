#!/usr/bin/env bash
# Installs the system packages gcnloc needs on Debian 12 (OpenCV 4.6 and the clang
# that the opencv crate's binding generator uses; SQLite, which rosbag2's .db3 bags are read
# with; Python 3 for the Python client; Graphviz,
# whose `dot` draws `gcnloc pipeline check --dot`; for the tests, ffmpeg and GStreamer's base
# and good plugins, which make the videos and streams a camera source is tested on), and the
# Python environment .venv at the repository's root: the suite's pinned packages
# (tests/requirements.txt: the iceoryx2 binding, numpy, pillow, the outside readers mcap,
# websockets and Foxglove's protobuf schemas, pytest) and the Python client (clients/python,
# editable). Safe to run twice; prints nothing when everything is already there. With
# --system, only the system packages (scripts/demo.sh: the demo needs no Python).
set -euo pipefail
system_only=false
[ "${1:-}" = "--system" ] && system_only=true
root="$(cd "$(dirname "$0")/.." && pwd)"

packages=(libopencv-dev clang libclang-dev pkg-config libsqlite3-dev python3 python3-venv graphviz)
# The tests make videos and streams: ffmpeg (H.264 MP4), GStreamer's videotestsrc and appsink
# (OpenCV 4.6's GStreamer backend reads them); iproute2's `ss` shows what gcnloc-ros binds.
# Not for the demo (--system).
test_packages=(ffmpeg gstreamer1.0-plugins-base gstreamer1.0-plugins-good iproute2)
$system_only || packages+=("${test_packages[@]}")

# The Python environment, made anew when the requirements or the client's pyproject change.
python_env() {
  local venv="$root/.venv" req="$root/tests/requirements.txt"
  local project="$root/clients/python/pyproject.toml"
  local stamp
  stamp="$(cat "$req" "$project" | sha256sum)"
  if [ -x "$venv/bin/python" ] && [ "$(cat "$venv/gcnloc-setup" 2>/dev/null)" = "$stamp" ]; then
    return 0
  fi
  echo "setup.sh: making $venv (pip: $(grep -v '^#' "$req" | tr '\n' ' ')and clients/python)" >&2
  rm -rf "$venv"
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q --disable-pip-version-check -r "$req"
  "$venv/bin/pip" install -q --disable-pip-version-check -e "$root/clients/python"
  echo "$stamp" > "$venv/gcnloc-setup"
}

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -eq 0 ]; then
  $system_only || python_env
  exit 0
fi

sudo=""
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "setup.sh: need root (or sudo) to install: ${missing[*]}" >&2; exit 1; }
  sudo="sudo"
fi

echo "setup.sh: installing ${missing[*]} (apt)" >&2
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -qq
$sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
$system_only || python_env
echo "setup.sh: done" >&2
