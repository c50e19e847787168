#!/usr/bin/env bash
# The main job (bootstraps .venv/ first). Until the walking demo exists this exports the
# model files and prints the robot's summary; extra arguments are ignored.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=bootstrap.sh
source "$root/scripts/bootstrap.sh"
cd "$root"
out="${AAUBOT_OUT:-out/main}"
mkdir -p "$out"
aaubot model export --urdf "$out/aaubot1.urdf" --mjcf "$out/aaubot1.xml"
aaubot model info
