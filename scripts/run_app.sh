#!/usr/bin/env bash
# Start the study app: experimenter console at http://localhost:$PORT, participants via ?token=...
# Health check: http://localhost:$PORT/_stcore/health
# Listens on 127.0.0.1 only (a reverse proxy on the host serves the world, docs/deploy.md) unless
# PECAN_STUDY_ADDRESS names another interface (0.0.0.0: every interface).
set -euo pipefail
cd "$(dirname "$0")/.."
PORT="${PORT:-8501}"
ADDRESS="${PECAN_STUDY_ADDRESS:-127.0.0.1}"
PY="${PY:-.venv/bin/python}"
export SDL_VIDEODRIVER="${SDL_VIDEODRIVER:-offscreen}"
# generate (and print once) the experimenter password if none is configured
"$PY" -m study.app.auth
exec "$PY" -m streamlit run study/app/main.py --server.address "$ADDRESS" --server.port "$PORT" \
  --server.headless true \
  --browser.gatherUsageStats false
