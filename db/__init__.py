"""Storage for the study platform: SQLAlchemy 2 models, sessions, one module per job, export.

`db` owns storage and knows nothing of the app, the models or the statistics. The schema lives in
`db.models`; migrations in `db/migrations` (Alembic). The jobs: `db.enrollment`,
`db.study_links`, `db.study_sessions`, `db.recording` (blocks, targets, attempts),
`db.questionnaires`, `db.event_log`, `db.settings`; `db.export` reads everything out. Only plain
frozen values (`db.values`), ints and strings leave `db`; its errors are the types of `db.errors`.
`db` is the only package that imports SQLAlchemy (`tests/test_layout.py`).
"""
