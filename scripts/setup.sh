#!/usr/bin/env bash
# Installs the system packages gcnloc needs on Debian 12 (OpenCV 4.6 and the clang
# that the opencv crate's binding generator uses; Python 3 for the Python client; Graphviz,
# whose `dot` draws `gcnloc pipeline check --dot`), and the
# Python client's pinned packages (clients/python/requirements.txt: the iceoryx2 binding,
# numpy, pillow) into .venv at the repository's root. Safe to run twice; prints nothing
# when everything is already there.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"

packages=(libopencv-dev clang libclang-dev pkg-config python3 python3-venv graphviz)

# The Python client's environment, made anew when its requirements change.
python_env() {
  local venv="$root/.venv" req="$root/clients/python/requirements.txt"
  if [ -x "$venv/bin/python" ] && cmp -s "$req" "$venv/requirements.txt"; then
    return 0
  fi
  echo "setup.sh: making $venv (pip: $(grep -v '^#' "$req" | tr '\n' ' '))" >&2
  rm -rf "$venv"
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q --disable-pip-version-check -r "$req"
  cp "$req" "$venv/requirements.txt"
}

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -eq 0 ]; then
  python_env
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
python_env
echo "setup.sh: done" >&2
