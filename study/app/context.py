"""Process-wide handles of the app: the database engine, the clock, the session resources."""

from __future__ import annotations

import os

import streamlit as st

from db.clock import utcnow
from db.session import Engine, default_url, init_db
from study.app import dev


def db_url() -> str:
    """`PECAN_STUDY_DB_URL`, else the default SQLite file under data/."""
    return os.environ.get("PECAN_STUDY_DB_URL") or default_url()


@st.cache_resource(show_spinner=False)
def _engine(url: str) -> Engine:
    return init_db(url)


def db_engine() -> Engine:
    """The migrated database of this app (created on first use)."""
    return _engine(db_url())


# the app's clock (aware UTC, `db.clock`): stamps every write the console makes and every page's display
now = utcnow


# the session engines' resources: (protocol, participant code) -> models, measures (see study.app.dev)
resources_for = dev.resources_for
