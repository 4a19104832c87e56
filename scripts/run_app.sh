#!/usr/bin/env bash
# Start the study app. Replaced by the real launcher when the app lands (issue: study app).
set -euo pipefail
echo "The study app is not built yet. What exists now: the 'pecan-study' command line"
echo "(.venv/bin/pecan-study --help) and the test suite (make test)."
