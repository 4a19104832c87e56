"""Process-wide handles of the app: the database engine, the clock, the session resources."""

from __future__ import annotations

import datetime as dt
import os

import streamlit as st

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


def now() -> dt.datetime:
    """The app's clock (aware UTC): stamps every write the console makes and every page's display."""
    return dt.datetime.now(dt.timezone.utc)


# the session engines' resources: (protocol, participant code) -> models, measures (see study.app.dev)
resources_for = dev.resources_for
