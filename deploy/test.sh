#!/usr/bin/env bash
# Does whatever set-up is missing (virtual environment, install with the test extras, models), then runs
# the test suite. Extra arguments go to pytest: `deploy/test.sh -m e2e`, `deploy/test.sh tests/common -x`.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
asa_ensure_venv "dev,train,piper"
asa_prepare_models
cd "$ASA_ROOT"
exec "$ASA_PY" -m pytest "$@"
