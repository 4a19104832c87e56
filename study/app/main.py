"""Entry point: `streamlit run study/app/main.py`. With `?token=…` the participant's session, with
`?study=…&join=…` a new participant through the study's anonymous link, else the experimenter
console."""

from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # `streamlit run` puts only this folder on the path
    sys.path.insert(0, str(ROOT))
os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")

import streamlit as st  # noqa: E402

from study.app import auth, console, participant, workers  # noqa: E402


@st.cache_resource(show_spinner=False)
def _first_start() -> bool:
    """Generate and print the experimenter password once per installation; start the worker
    processes that render clips and run the robot (`study.app.workers`)."""
    auth.ensure_password()
    workers.warm_up_in_background()
    return True


def main() -> None:
    st.set_page_config(page_title="Behaviour study", layout="wide")
    _first_start()
    token = st.query_params.get("token")
    if token:
        participant.render(token)
    elif "join" in st.query_params:  # an anonymous study link: registers a participant on arrival
        participant.join(st.query_params.get("study"), st.query_params.get("join"))
    else:
        console.render()


# Streamlit runs this file as __main__; a worker process of study.app.workers (multiprocessing's
# spawn) imports the parent's main file again as __mp_main__ and must not draw or start anything
if __name__ != "__mp_main__":
    main()
