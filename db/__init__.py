"""Storage for the study platform: SQLAlchemy 2 models, sessions, repository functions, export.

`db` owns storage and knows nothing of the app, the models or the statistics. The schema lives in
`db.models`; migrations in `db/migrations` (Alembic).
"""
