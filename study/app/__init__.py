"""The Streamlit study app: `streamlit run study/app/main.py` (or `make app`). See docs/app.md."""
