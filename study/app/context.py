"""Process-wide handles of the app: the database engine, cached renders, the session engines."""

from __future__ import annotations

import datetime as dt
import os

import streamlit as st
from sqlalchemy.engine import Engine

from db.session import default_url, init_db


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
    return dt.datetime.now(dt.timezone.utc)
