#!/usr/bin/env bash
# Does whatever set-up is missing (virtual environment, install, models), then runs the live stack:
# `asa up` with the same options (default: the simulator profile). Ctrl-C or --for SECONDS stops it cleanly.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh"
asa_ensure_venv "train"
asa_prepare_models
cd "$ASA_ROOT"
exec "$ASA_VENV/bin/asa" up "$@"
