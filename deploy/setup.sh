# Sourced by deploy/up.sh and deploy/test.sh: creates .venv and installs the project when missing or when
# pyproject.toml changed, then prepares the models the services load. Safe to run again: it skips what is done.
ASA_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
ASA_VENV="${ASA_VENV:-$ASA_ROOT/.venv}"
ASA_PY="$ASA_VENV/bin/python"

asa_python() {
  for candidate in python3.11 python3; do
    if command -v "$candidate" >/dev/null 2>&1 && "$candidate" -c 'import sys; sys.exit(sys.version_info < (3, 11))'; then
      echo "$candidate"; return 0
    fi
  done
  echo "deploy: Python >= 3.11 is needed (python3.11 or python3 on PATH)" >&2
  return 1
}

asa_ensure_venv() {
  local extras="$1"
  local stamp="$ASA_VENV/.asa-installed"
  local want
  want="$(sha256sum "$ASA_ROOT/pyproject.toml" | cut -c1-16) [$extras]"
  if [ ! -x "$ASA_PY" ]; then
    echo "deploy: creating $ASA_VENV"
    "$(asa_python)" -m venv "$ASA_VENV"
  fi
  if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    echo "deploy: installing affective-shared-autonomy[$extras] into $ASA_VENV (first run takes a few minutes)"
    "$ASA_PY" -m pip install --quiet --upgrade pip
    # torch is pinned to 2.13.0 (CPU) in the train extra: a looser pin would pull a multi-GB CUDA build.
    "$ASA_PY" -m pip install --quiet -e "$ASA_ROOT[$extras]"
    echo "$want" > "$stamp"
  fi
}

asa_prepare_models() {
  "$ASA_PY" -m models.prepare
}
