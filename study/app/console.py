"""The experimenter console (password-protected): participants, models, live progress, data."""

from __future__ import annotations

import io
import os
import tempfile
import time
import zipfile
from pathlib import Path
from typing import Any, Optional

import pandas as pd
import streamlit as st

from db import repository as repo
from db.export import export_csv
from study import models
from study.app import auth, context, links, workers
from study.engine import EngineError, SessionEngine
from study.protocols import available_protocols, load_protocol


def login() -> bool:
    """Ask for the password; True once the experimenter is logged in."""
    if st.session_state.get("admin"):
        return True
    st.title("Experimenter console")
    with st.form("login"):
        pw = st.text_input("Password", type="password", key="admin_pw")
        ok = st.form_submit_button("Log in")
    if ok:
        if auth.console_login(pw):  # rate-limited, locks out (study.app.auth)
            st.session_state["admin"] = True
            repo.log_event(context.db_engine(), "console_login", now=context.now())
            st.rerun()
        st.error("Wrong password.")
        repo.log_event(context.db_engine(), "error", "console login refused", payload={"reason": "bad_password"},
                       now=context.now())
    return False


def progress_table(study_id: str) -> pd.DataFrame:
    """One row per session: code, order, status, current step, real attempts, targets done."""
    rows = [
        {"code": p.code, "order": " → ".join(p.condition_order), "status": p.status, "withdrawn": p.withdrawn,
         "step": p.current_step or "", "real attempts": p.real_attempts, "targets done": p.targets_done,
         "simulated": p.simulated}
        for p in repo.session_progress(context.db_engine(), study_id)
    ]
    return pd.DataFrame(rows)


def participant_link(token: str) -> str:
    """The absolute participant URL for this server (`$PECAN_STUDY_BASE_URL`, else the address
    this browser reached the console at, else http://localhost:8501)."""
    base = os.environ.get(links.BASE_URL_ENV) or ""
    if not base:
        try:
            base = (st.context.url or "").split("?")[0]
        except Exception:
            base = ""
    return links.participant_link(token, base or None)


def register(study_id: str) -> None:
    with st.form("register", clear_on_submit=True):
        code = st.text_input("New participant code (pseudonymous, e.g. P07)", key="new_code")
        ok = st.form_submit_button("Register")
    if ok:
        try:
            reg = repo.register_participant(context.db_engine(), code.strip(), study_id, now=context.now())
        except ValueError as exc:
            st.error(str(exc))
            repo.log_event(context.db_engine(), "error", str(exc), payload={"reason": "register"}, now=context.now())
            return
        st.session_state["pick"] = reg.code  # show the new participant's panel
        st.success(f"Registered {reg.code}: order {' → '.join(reg.condition_order)}")


def show_model_quality(domain: str, code: str) -> None:
    """The decoded quality of the prepared models (what a participant will meet), with warnings."""
    for method, quality in models.stored_quality(domain, code).items():
        if quality is None:
            st.caption(f"{method}: decoded quality not measured (prepared before it was recorded; retrain to measure)")
            continue
        spread = ", ".join(f"{v:.1f}" for v in quality["spread_median"])
        st.caption(f"{method}: {quality['agreement']:.0%} of the interface's points give the same style in every "
                   f"task; {quality['out_of_range']:.0%} of decoded styles out of range; median cross-task "
                   f"spread {spread}; monotonicity per task "
                   + ", ".join(f"{m:.2f}" for m in quality["monotonicity"]))
        for warning in quality["warnings"]:
            st.warning(f"{method}: {warning}. Check the model before a participant uses it.")


# where the robot models' demonstrations come from: the protocols have no demonstration step
ROBOT_DEMOS_NOTE = (
    "Demonstrations: none are asked of the participant (this protocol has no demonstration step). "
    "The models train on the built-in demonstrator's demos: 3 per shared task (closest, middle, "
    "farthest) and the 2 Pour Coffee extremes, varied by this participant's seed "
    "(`study.datasets.robot`). Recorded extremes can be turned into a data set file with "
    "`pecan-study data robot --participant CODE --import-pour A --import-pour B --out FILE`, "
    "but Prepare models does not read that file."
)


def prepare_models(study_id: str, code: str) -> None:
    """Train (robot: per participant) or check (driving: cached once) the models, with a progress bar."""
    protocol = load_protocol(study_id)
    ready = models.robot_models_ready(code) if protocol.domain == "robot" else models.driving_model_path().is_file()
    st.markdown(f"Models: **{'ready' if ready else 'not prepared'}**")
    if ready:
        show_model_quality(protocol.domain, code)
    if protocol.domain == "robot":
        st.caption(ROBOT_DEMOS_NOTE)
    if not ready and protocol.domain == "robot":
        st.warning("Prepare this participant's models before they reach the first target.")
    if st.button("Prepare models" if not ready else "Retrain models", key=f"prep-{code}"):
        bar = st.progress(0.0, text="starting")

        def progress(frac: float, msg: str) -> None:
            bar.progress(max(0.0, min(1.0, frac)), text=msg)

        asked = time.time()  # Prepare clicked on two servers at once: trained once (study.models.store)
        try:  # trained in a worker process: this server's other sessions go on meanwhile
            if protocol.domain == "robot":
                workers.call_with_progress(models.prepare_robot_models, code, progress=progress, requested_at=asked)
                models.forget_robot(code)
            else:
                workers.call_with_progress(models.ensure_driving_model, progress=progress, force=ready, requested_at=asked)
                models.clear_cache()
        except Exception as exc:
            st.error(f"Model preparation failed: {exc}")
            repo.log_event(context.db_engine(), "error", f"model preparation failed: {exc}",
                           payload={"reason": "models", "code": code}, now=context.now())
            return
        repo.log_event(context.db_engine(), "models_prepared", code, now=context.now())
        st.success("Models ready.")


def participant_panel(study_id: str, code: str) -> None:
    eng = context.db_engine()
    sess = next((s for s in repo.session_progress(eng, study_id) if s.code == code), None)
    if sess is None:
        st.warning(f"{code} is not registered in this study.")
        return
    st.markdown(f"**{code}** — order: {' → '.join(sess.condition_order)} · status: {sess.status} · step: {sess.current_step or '—'}")
    link = participant_link(sess.token)
    st.markdown("Participant link (open it on the participant's screen):")
    st.code(link, language=None)
    st.link_button("Start the session (open participant view)", link)
    prepare_models(study_id, code)
    c1, c2, c3 = st.columns(3)
    if protocol_has_practice(study_id):
        skip_practice(c1, eng, sess, code)
    else:
        c1.caption("No practice in this protocol.")
    if c2.button("Mark withdrawn", key=f"wd-{code}"):

        repo.withdraw_participant(eng, code, now=context.now())
        repo.log_event(eng, "withdraw", code, session_id=sess.session_id, now=context.now())
        st.success(f"{code} withdrawn (kept, excluded from analysis).")
    confirm = c3.checkbox(f"Yes, delete all data of {code}", key=f"delc-{code}")
    if c3.button("Delete data", disabled=not confirm, key=f"del-{code}"):
        repo.delete_participant(eng, code, now=context.now())
        repo.log_event(eng, "delete", now=context.now())  # no code: nothing may name them afterwards
        st.success(f"All data of {code} deleted.")


def protocol_has_practice(study_id: str) -> bool:
    """Whether the study's protocol has a practice block (`practice:` in its YAML)."""
    return load_protocol(study_id).practice is not None


def skip_practice(col: Any, eng: Any, sess: Any, code: str) -> None:
    """The Skip practice button: enabled while the participant is in a practice block."""
    in_practice = "/practice/" in (sess.current_step or "")
    if col.button("Skip practice", key=f"skip-{code}", disabled=not in_practice,
                  help=None if in_practice else "Enabled while the participant is in a practice block."):
        try:
            SessionEngine.open(eng, sess.token, resources=context.resources_for, clock=context.now).skip_practice()
            st.success("Practice skipped.")
        except EngineError as exc:
            st.error(str(exc))


def data_tools() -> None:
    url = context.db_url()
    c1, c2 = st.columns(2)
    if c1.button("Export CSV", key="export"):
        with tempfile.TemporaryDirectory() as tmp:
            paths = export_csv(url, tmp)
            buf = io.BytesIO()
            with zipfile.ZipFile(buf, "w") as z:
                for p in paths:
                    z.write(p, Path(p).name)
        st.session_state["export_zip"] = buf.getvalue()
        repo.log_event(context.db_engine(), "export", f"{len(paths)} files", now=context.now())
    if "export_zip" in st.session_state:
        c1.download_button("Download export (zip)", st.session_state["export_zip"], "pecan_study_export.zip", key="export_dl")
    if c2.button("Build report", key="report"):
        try:
            from analysis.report import build_report  # heavy (statistics, figures): only when asked

            out = Path(tempfile.mkdtemp(prefix="pecan_report_"))
            html = build_report(db_url=url, out_dir=out)
            st.session_state["report_html"] = Path(html).read_bytes()
            repo.log_event(context.db_engine(), "report", str(html), now=context.now())
        except Exception as exc:
            st.error(f"The report could not be built: {exc}")
            repo.log_event(context.db_engine(), "error", f"report failed: {exc}", payload={"reason": "report"},
                           now=context.now())
    if "report_html" in st.session_state:
        c2.download_button("Download report (HTML)", st.session_state["report_html"], "report.html", key="report_dl")


def render() -> None:
    if not login():
        return
    st.title("Experimenter console")
    study_id = st.selectbox("Study", available_protocols(), key="study")
    protocol = load_protocol(study_id)
    if st.session_state.get("ensured") != study_id:
        repo.ensure_study(context.db_engine(), protocol.id, protocol.title, protocol.conditions, now=context.now())
        st.session_state["ensured"] = study_id
    st.caption(protocol.title)
    tab_p, tab_live, tab_data = st.tabs(["Participants", "Live progress", "Data"])
    with tab_p:
        register(study_id)
        table = progress_table(study_id)
        codes = list(table["code"]) if len(table) else []
        code: Optional[str] = st.selectbox("Participant", codes, index=len(codes) - 1 if codes else None, key="pick")
        if code:
            participant_panel(study_id, code)
    with tab_live:
        live(study_id)
    with tab_data:
        data_tools()


@st.fragment(run_every=5)
def live(study_id: str) -> None:
    """Sessions of the study, refreshed every 5 s."""
    table = progress_table(study_id)
    if len(table):
        st.dataframe(table, hide_index=True)
    else:
        st.info("No participants yet.")
