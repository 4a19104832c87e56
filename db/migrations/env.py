"""Alembic environment: runs migrations on the engine handed over by `db.session.init_db`.

No alembic.ini is involved; `db.session.alembic_config()` builds the configuration in code. For
command-line use (`alembic revision --autogenerate`), set `sqlalchemy.url` on the config or the
env variable `PECAN_STUDY_DB_URL`.
"""

from __future__ import annotations

from alembic import context
from sqlalchemy import text

from db.models import Base
from db.session import default_url, make_engine

# any constant: serialises concurrent `init_db` runs against one PostgreSQL database
_PG_MIGRATION_LOCK = 7_301_115


def run_migrations_online() -> None:
    """Migrate inside one transaction (DDL is transactional on SQLite and PostgreSQL)."""
    config = context.config
    engine = config.attributes.get("engine")
    owned = engine is None
    if owned:
        engine = make_engine(config.get_main_option("sqlalchemy.url") or default_url())
    try:
        with engine.connect() as connection:
            context.configure(
                connection=connection,
                target_metadata=Base.metadata,
                render_as_batch=connection.dialect.name == "sqlite",
                compare_type=True,
            )
            with context.begin_transaction():
                if connection.dialect.name == "postgresql":
                    connection.execute(
                        text("SELECT pg_advisory_xact_lock(:k)"), {"k": _PG_MIGRATION_LOCK}
                    )
                context.run_migrations()
    finally:
        if owned:
            engine.dispose()


if context.is_offline_mode():
    raise SystemExit("offline (SQL script) migrations are not supported; run against a database")
run_migrations_online()
