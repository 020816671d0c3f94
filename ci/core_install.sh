#!/usr/bin/env bash
# A core install in a fresh venv: `pip install .` with no extras, then the checks of ci/core_checks.py (import,
# make + reset + step of every registered env, `lathe-env --help` and each command's --help, the one-line errors
# of the commands that need an extra) and the console script itself.
#
#     bash ci/core_install.sh               # python3 from PATH (PY=python3.12 for another one)
#     bash ci/core_install.sh --evaluate    # also `lathe-env evaluate --policy passive --reduced`
#     KEEP_VENV=1 bash ci/core_install.sh   # keep the venv (its path is printed) to look around in it
#
# The venv and a copy of the repository's files (git ls-files: a stale build/ of the checkout cannot leak into the
# wheel, and nothing is written into the checkout) live in a new temporary folder, removed at the end. pip takes the
# wheels from its cache, $PIP_FIND_LINKS or the index as configured. Not part of `make test`: installing numpy,
# scipy, numba and gymnasium and compiling the kernels takes about a minute even from the cache.
set -euo pipefail

ROOT="$(cd "$(dirname "$0")/.." && pwd)"
PY="${PY:-python3}"
unset PYTHONPATH  # the checkout must not stand in for the install
WORK="$(mktemp -d /tmp/lathe_env_core.XXXXXX)"
if [ -z "${KEEP_VENV:-}" ]; then
    trap 'rm -rf "$WORK"' EXIT
fi
START=$SECONDS

echo "core_install.sh: copying the repository's files to $WORK/src"
mkdir "$WORK/src"
(cd "$ROOT" && git ls-files -z --cached --others --exclude-standard \
    | while IFS= read -r -d '' f; do if [ -e "$f" ]; then printf '%s\0' "$f"; fi; done \
    | tar --null -T - -cf -) | tar -C "$WORK/src" -xf -

echo "core_install.sh: $PY -m venv, pip install . (no extras)"
"$PY" -m venv "$WORK/venv"
VPY="$WORK/venv/bin/python"
"$VPY" -m pip install -q "$WORK/src"
INSTALLED="$("$VPY" -m pip list --format=freeze --exclude pip --exclude setuptools | tr '\n' ' ')"
echo "core_install.sh: installed: $INSTALLED"
if "$VPY" -m pip show -q torch >/dev/null 2>&1; then
    echo "core_install.sh: FAIL: torch was installed by a core install" >&2
    exit 1
fi

cd "$WORK"  # not the checkout: lathe_env must come from the venv
"$VPY" -c 'import sys, lathe_env; assert lathe_env.__file__.startswith(sys.prefix), lathe_env.__file__'
"$VPY" "$ROOT/ci/core_checks.py" "$@"
"$WORK/venv/bin/lathe-env" --help >/dev/null
"$WORK/venv/bin/lathe-env" evaluate --help >/dev/null
echo "ok: the console script: lathe-env --help, lathe-env evaluate --help"
echo "core_install.sh: passed in $((SECONDS - START)) s${KEEP_VENV:+ (venv kept: $WORK/venv)}"
