#!/usr/bin/env bash
# Create .venv and install requirements.txt into it (pinned ROS 2 Kilted wheels and the rest),
# then rewrite the wheels' CMake export paths (tools/fix_cmake_exports.py says why).
# Idempotent: the stamp file records the hash of requirements.txt that was installed.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
venv="${ILC_VENV:-$root/.venv}"
req="${ILC_REQUIREMENTS:-$root/requirements.txt}"
stamp="$venv/.ilc-requirements.sha256"
want="$(sha256sum "$req" | cut -d' ' -f1)"

if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi
python="${PYTHON:-python3}"
if ! "$python" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
  echo "bootstrap: the ROS 2 Kilted wheels need CPython 3.11; $python is $("$python" --version 2>&1)" >&2
  exit 1
fi
[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
log="$(mktemp)"
echo "bootstrap: installing $(grep -c '==' "$req") pinned packages into $venv"
if ! "$venv/bin/python" -m pip install --disable-pip-version-check -q -r "$req" >"$log" 2>&1; then
  failed="$(grep -oE '(for|distribution|version of|satisfies the requirement) [A-Za-z0-9._-]+==[^ )]+' "$log" | awk '{print $NF}' | sort -u | tr '\n' ' ')"
  cat "$log" >&2
  echo "bootstrap: FAILED to install pinned wheel(s): ${failed:-see pip output above}" >&2
  rm -f "$log"
  exit 1
fi
rm -f "$log"
"$venv/bin/python" "$root/tools/fix_cmake_exports.py" "$venv"
echo "$want" >"$stamp"
