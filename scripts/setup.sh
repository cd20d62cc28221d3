#!/usr/bin/env bash
# One-command set-up on a fresh Debian/Ubuntu machine: system libraries for MuJoCo's offscreen
# renderer (Mesa EGL/llvmpipe and OSMesa), a virtual environment in .venv, and vgai with its
# dev extras at the exact versions of constraints.txt. Safe to re-run.
#   TORCH_INDEX=URL   where to get the CPU build of torch first (default: PyTorch's CPU index);
#                     if that fails, whatever pip's configured index serves is used.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PKGS=(libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libglx-mesa0 libosmesa6)
missing=()
for p in "${APT_PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  echo "setup: installing system packages: ${missing[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
PIP=(.venv/bin/python -m pip)
"${PIP[@]}" install -q --upgrade pip
# torch first, alone (its dependencies come with vgai's below, pinned): the CPU build. The public
# index's torch==2.13.0 is the CUDA build (GBs of nvidia-* wheels), so try PyTorch's CPU index
# first, quickly (no retries, short timeout), then fall back to the configured index.
TORCH_INDEX=${TORCH_INDEX:-https://download.pytorch.org/whl/cpu}
TORCH=$(grep -E '^torch==' constraints.txt)
if ! "${PIP[@]}" install -q --no-deps --timeout 10 --retries 0 --index-url "$TORCH_INDEX" \
     "$TORCH"; then
  echo "setup: $TORCH_INDEX unreachable or without $TORCH; using pip's configured index"
  "${PIP[@]}" install -q --no-deps "$TORCH"
fi
"${PIP[@]}" install -q -c constraints.txt -e ".[dev]"
echo "setup: done — activate with: source .venv/bin/activate"
