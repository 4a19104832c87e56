#!/usr/bin/env bash
# Start the study app: experimenter console at http://localhost:$PORT, participants via ?token=...
# Health check: http://localhost:$PORT/_stcore/health
set -euo pipefail
cd "$(dirname "$0")/.."
PORT="${PORT:-8501}"
PY="${PY:-.venv/bin/python}"
export SDL_VIDEODRIVER="${SDL_VIDEODRIVER:-offscreen}"
# generate (and print once) the experimenter password if none is configured
"$PY" -m study.app.auth
exec "$PY" -m streamlit run study/app/main.py --server.port "$PORT" --server.headless true \
  --browser.gatherUsageStats false
