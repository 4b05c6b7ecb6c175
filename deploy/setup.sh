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
  # $1: comma-separated extras. Skips the install when pyproject.toml is unchanged and the installed extras
  # already include the wanted ones (so deploy/up.sh after deploy/test.sh installs nothing).
  local extras="$1"
  local stamp="$ASA_VENV/.asa-installed"
  local hash have="" wanted
  hash="$(sha256sum "$ASA_ROOT/pyproject.toml" | cut -c1-16)"
  if [ ! -x "$ASA_PY" ]; then
    echo "deploy: creating $ASA_VENV"
    "$(asa_python)" -m venv "$ASA_VENV"
  fi
  if [ -f "$stamp" ] && [ "$(cut -d' ' -f1 "$stamp")" = "$hash" ]; then
    have="$(cut -d' ' -f2 "$stamp")"
  fi
  wanted="$(echo "$extras,$have" | tr ',' '\n' | sed '/^$/d' | sort -u | paste -sd, -)"
  if [ "$have" = "$wanted" ]; then
    return 0
  fi
  echo "deploy: installing affective-shared-autonomy[$wanted] into $ASA_VENV (first run takes a few minutes)"
  local log="$ASA_VENV/install.log"
  # torch is pinned to 2.13.0 (CPU) in the train extra: a looser pin would pull a multi-GB CUDA build.
  if ! { "$ASA_PY" -m pip install --upgrade pip && "$ASA_PY" -m pip install -e "$ASA_ROOT[$wanted]"; } >"$log" 2>&1; then
    tail -n 30 "$log" >&2
    echo "deploy: install failed; full log in $log" >&2
    return 1
  fi
  echo "$hash $wanted" > "$stamp"
}

asa_prepare_models() {
  "$ASA_PY" -m models.prepare
}
