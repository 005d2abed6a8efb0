#!/usr/bin/env bash
# Create the venv of one ROS 2 distribution and install its pinned requirements into it
# (requirements/<distro>.txt, which includes requirements/common.txt), then rewrite the
# wheels' CMake export paths (tools/fix_cmake_exports.py says why).
# Idempotent: the stamp file records the hash of the requirement files that were installed.
# Environment: ROS_DISTRO (jazzy | kilted, default jazzy), ILC_VENV, ILC_REQUIREMENTS, PYTHON.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
distro="${ROS_DISTRO:-jazzy}"
case "$distro" in
  jazzy|kilted) ;;
  *) echo "bootstrap: ROS_DISTRO=$distro is not supported; use jazzy (default) or kilted" >&2; exit 1 ;;
esac
venv="${ILC_VENV:-$root/.venv/$distro}"
req="${ILC_REQUIREMENTS:-$root/requirements/$distro.txt}"
stamp="$venv/.ilc-requirements.sha256"
# The requirement file and every file it includes with -r (relative to it).
files=("$req")
while read -r inc; do files+=("$(dirname "$req")/$inc"); done < <(sed -n 's/^-r[[:space:]]*//p' "$req")
want="$(cat "${files[@]}" | sha256sum | cut -d' ' -f1)"

if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi
python="${PYTHON:-python3}"
if ! "$python" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
  echo "bootstrap: the ROS 2 $distro wheels need CPython 3.11; $python is $("$python" --version 2>&1)" >&2
  exit 1
fi
[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
log="$(mktemp)"
echo "bootstrap: installing $(cat "${files[@]}" | grep -c '==') pinned packages (ROS 2 $distro) into $venv"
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
