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

from db import enrollment, event_log, study_links, study_sessions
from db.export import export_csv
from db.values import SessionProgress
from study import models
from study.app import auth, console_session, console_state, context, links, prepare_eta, workers
from study.engine import EngineError, SessionEngine
from study.protocols import available_protocols, load_protocol, study_domains


def login() -> bool:
    """Ask for the password; True once the experimenter is logged in. A valid console cookie
    (`study.app.console_session`) logs this browser in again after a reload."""
    if st.session_state.get("admin"):
        return True
    cookie = console_session.from_browser()
    if not st.session_state.get("logged_out") and console_session.logged_in(context.db_engine(), cookie):
        st.session_state["admin"] = True
        console_state.set_login(cookie)  # a reload of this login: its issued links are kept
        return True
    st.title("Experimenter console")
    with st.form("login"):
        pw = st.text_input("Password", type="password", key="admin_pw")
        ok = st.form_submit_button("Log in")
    if ok:
        if auth.console_login(pw):  # rate-limited, locks out (study.app.auth)
            st.session_state["admin"] = True
            st.session_state["logged_out"] = False
            st.session_state["set_cookie"] = st.session_state["console_cookie"] = console_session.issue()
            console_state.set_login(st.session_state["set_cookie"])
            event_log.log_event(context.db_engine(), "console_login", now=context.now())
            st.rerun()
        st.error("Wrong password.")
        event_log.log_event(context.db_engine(), "error", "console login refused", payload={"reason": "bad_password"},
                            now=context.now())
    return False


def logout_button() -> None:
    """Set the cookie a login asked for; a Log out button that clears it and revokes it."""
    if "set_cookie" in st.session_state:
        console_session.write_cookie(st.session_state.pop("set_cookie"))
    if st.sidebar.button("Log out", key="logout"):
        # revoked on the server: a copy of the cookie (another browser, a proxy's log) opens nothing
        for value in {console_session.from_browser(), st.session_state.pop("console_cookie", None)} - {None}:
            console_session.revoke(context.db_engine(), value)
        event_log.log_event(context.db_engine(), "console_logout", now=context.now())
        st.session_state["admin"] = False
        st.session_state["logged_out"] = True  # the browser still sends the old cookie this session
        st.session_state["clear_cookie"] = True
        console_state.forget_login()
        st.rerun()


def flash(kind: str, message: str) -> None:
    """Show `message` (success/error/warning/info) after the rerun that follows an action."""
    st.session_state.setdefault("flash", []).append((kind, message))


def show_flash() -> None:
    for kind, message in st.session_state.pop("flash", []):
        getattr(st, kind)(message)


def step_text(p: SessionProgress) -> str:
    """Where the participant is, in words the console can trust: finished, declined, withdrawn
    (with the step they were at), not started, or the engine's step id."""
    if p.withdrawn or p.status == "withdrawn":
        return f"withdrawn (was at {p.current_step})" if p.current_step else "withdrawn"
    if p.status == "completed":
        return "finished"
    if p.status == "declined":
        return "declined consent"
    if p.status == "registered":
        return "not started" if not p.current_step or p.current_step == "consent" else p.current_step
    return p.current_step or "—"


def status_text(p: SessionProgress) -> str:
    """The session's status; a withdrawn participant reads withdrawn whatever the session says."""
    return "withdrawn" if p.withdrawn else p.status


def progress_table(study_id: str) -> pd.DataFrame:
    """One row per session: code, order, status, where they are, real attempts and finished
    targets of the test blocks (practice excluded)."""
    rows = [
        {"code": p.code, "order": " → ".join(p.condition_order), "status": status_text(p), "step": step_text(p),
         "real attempts (test)": p.real_attempts, "targets done": p.targets_done, "simulated": p.simulated}
        for p in study_sessions.session_progress(context.db_engine(), study_id)
    ]
    return pd.DataFrame(rows)


def base_url() -> Optional[str]:
    """This server's public address: `$PECAN_STUDY_BASE_URL`, else the address this browser
    reached the console at (None: `links.base_url()`)."""
    base = os.environ.get(links.BASE_URL_ENV) or ""
    if not base:
        try:
            base = (st.context.url or "").split("?")[0]
        except Exception:
            base = ""
    return base or None


def participant_link(token: str) -> str:
    """The absolute participant URL for this server (see `base_url`)."""
    return links.participant_link(token, base_url())


def register(study_id: str) -> None:
    with st.form("register", clear_on_submit=True):
        code = st.text_input("New participant code (pseudonymous, e.g. P07)", key="new_code")
        ok = st.form_submit_button("Register")
    if ok:
        try:
            from study.plan import ensure_plan
            from study.protocols import load_protocol, load_protocol_data

            # registers a declared analysis plan (this enrollment freezes it); refuses a
            # protocol changed after the freeze (db.plans.PlanFrozen is a ValueError)
            ensure_plan(context.db_engine(), load_protocol(study_id), load_protocol_data(study_id),
                        now=context.now())
            reg = enrollment.register_participant(context.db_engine(), code.strip(), study_id, now=context.now())
        except ValueError as exc:
            st.error(str(exc))
            event_log.log_event(context.db_engine(), "error", str(exc), payload={"reason": "register"}, now=context.now())
            return
        st.session_state["pick"] = reg.code  # show the new participant's panel
        remember_link(reg.code, reg.token)
        st.success(f"Registered {reg.code}: order {' → '.join(reg.condition_order)}")


def remember_link(code: str, token: str) -> None:
    """Keep a just-issued link for this console login (`console_state`): the database keeps a
    keyed hash of its token (`db.tokens`), so the console can show a link only after issuing it."""
    console_state.remember_link(code, participant_link(token))


def link_panel(study_id: str, code: str) -> None:
    """The participant's link if it was issued in this console login (a reload keeps it), and
    "Issue a new link" (which invalidates the old one: the participant must get the new link)."""
    link = console_state.issued_link(code)
    if link:
        st.markdown("Participant link (open it on the participant's screen; it is shown only in this console "
                    "login, the database keeps only a hash of it):")
        st.code(link, language=None)
        st.link_button("Start the session (open participant view)", link)
    else:
        st.caption(f"The link of {code} was shown when it was issued; the database keeps only a hash of it. "
                   "Issuing a new link makes the old one stop working.")
    if st.button("Issue a new link", key=f"reissue-{code}"):
        try:
            token = enrollment.reissue_token(context.db_engine(), code, study_id, now=context.now())
        except ValueError as exc:
            st.error(str(exc))
            return
        remember_link(code, token)
        st.rerun()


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
    """Train (robot: per participant) or check (driving: cached once) the models, with a progress
    bar; the page is redrawn afterwards, so the state shown is the one after preparing."""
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
        asked = time.time()  # Prepare clicked on two servers at once: trained once (study.models.store)
        expected = prepare_eta.expected_s(protocol.domain, event_log.recent_event_payloads(context.db_engine(), "models_prepared"))
        bar = prepare_eta.MonotoneBar(st.progress(0.0))
        last = ["starting"]

        def progress(frac: Optional[float] = None, msg: Optional[str] = None) -> None:
            last[0] = msg or last[0]
            bar.update(frac, prepare_eta.bar_text(last[0], time.time() - asked, expected))

        progress(0.0)
        try:  # trained in a worker process: this server's other sessions go on meanwhile
            if protocol.domain == "robot":
                workers.call_with_progress(models.prepare_robot_models, code, progress=progress, tick=progress,
                                           requested_at=asked)
                models.forget_robot(code)
            else:
                workers.call_with_progress(models.ensure_driving_model, progress=progress, tick=progress, force=ready,
                                           requested_at=asked)
                models.clear_cache()
        except Exception as exc:
            flash("error", f"Model preparation failed: {exc}")
            event_log.log_event(context.db_engine(), "error", f"model preparation failed: {exc}",
                                payload={"reason": "models", "code": code}, now=context.now())
            st.rerun()
        event_log.log_event(context.db_engine(), "models_prepared", code, now=context.now(),
                            payload={"domain": protocol.domain, "seconds": round(time.time() - asked, 1)})
        flash("success", "Models ready.")
        st.rerun()


def participant_panel(study_id: str, code: str) -> None:
    """One participant: status, link, models and the actions; every action redraws the page."""
    eng = context.db_engine()
    sess = next((s for s in study_sessions.session_progress(eng, study_id) if s.code == code), None)
    if sess is None:
        st.warning(f"{code} is not registered in this study.")
        return
    show_flash()
    live_status(study_id, code, panel_shape(sess))
    ended = sess.withdrawn or sess.status in ("withdrawn", "declined", "completed")
    if sess.withdrawn or sess.status == "withdrawn":
        st.info(f"{code} is withdrawn: kept, excluded from analysis and from the order balance; their link "
                "shows 'session ended'.")
        if st.button(f"Reinstate {code} (undo the withdrawal)", key=f"rein-{code}"):
            try:
                enrollment.reinstate_participant(eng, code, now=context.now())
                flash("success", f"{code} reinstated: they continue where they were.")
            except ValueError as exc:
                flash("error", str(exc))
            st.rerun()
    elif sess.status == "declined":
        st.info(f"{code} did not consent: nothing else is recorded; their link shows the thank-you page.")
    if not ended or sess.status == "completed":
        link_panel(study_id, code)
    if not ended:
        prepare_models(study_id, code)
    c1, c2, c3 = st.columns(3)
    if not ended:
        if protocol_has_practice(study_id):
            skip_practice(c1, eng, sess, code)
        else:
            c1.caption("No practice in this protocol.")
        if c2.button("Mark withdrawn", key=f"wd-{code}"):
            try:  # (another console may have deleted them meanwhile)
                enrollment.withdraw_participant(eng, code, now=context.now())  # logs the withdraw event itself
                flash("success", f"{code} withdrawn (kept, excluded from analysis). Reinstate undoes it.")
            except ValueError as exc:
                flash("error", str(exc))
            st.rerun()
    confirm = c3.checkbox(f"Yes, delete all data of {code}", key=f"delc-{code}")
    if c3.button("Delete data", disabled=not confirm, key=f"del-{code}"):
        try:
            enrollment.delete_participant(eng, code, now=context.now())  # logs participant_deleted, no code
            flash("success", f"All data of {code} deleted.")
            console_state.forget_link(code)
        except ValueError as exc:
            flash("error", str(exc))
        st.session_state["pick_next"] = None  # the deleted participant's panel is gone
        st.rerun()


LIVE_S = 5  # s between refreshes of the participant's status line (and of the Live progress tab)


def status_line(sess: SessionProgress) -> str:
    """The participant panel's first line: code, order, status, step, real attempts."""
    return (f"**{sess.code}** — order: {' → '.join(sess.condition_order)} · status: **{status_text(sess)}** · "
            f"step: {step_text(sess)} · real attempts (test): {sess.real_attempts}")


def panel_shape(sess: Optional[SessionProgress]) -> tuple[Any, ...]:
    """What decides the panel's buttons (status; in a practice block or not): the panel is drawn
    again when it changes."""
    if sess is None:
        return ("gone",)
    return (status_text(sess), sess.status, "/practice/" in (sess.current_step or ""))


@st.fragment(run_every=LIVE_S)
def live_status(study_id: str, code: str, drawn: tuple[Any, ...]) -> None:
    """The status line, read again every LIVE_S seconds while the panel is open (the participant
    moves on meanwhile); the whole page is redrawn when the buttons must change (`panel_shape`),
    e.g. Skip practice enabled once they reach the practice, Mark withdrawn gone once they finish."""
    sess = next((s for s in study_sessions.session_progress(context.db_engine(), study_id) if s.code == code), None)
    if panel_shape(sess) != drawn:
        st.rerun(scope="app")
    st.markdown(status_line(sess))


def protocol_has_practice(study_id: str) -> bool:
    """Whether the study's protocol has a practice block (`practice:` in its YAML)."""
    return load_protocol(study_id).practice is not None


def skip_practice(col: Any, eng: Any, sess: Any, code: str) -> None:
    """The Skip practice button: enabled while the participant is in a practice block."""
    in_practice = "/practice/" in (sess.current_step or "")
    if col.button("Skip practice", key=f"skip-{code}", disabled=not in_practice,
                  help=None if in_practice else "Enabled while the participant is in a practice block."):
        try:
            SessionEngine.for_session(eng, sess.session_id, resources=context.resources_for,
                                      clock=context.now).skip_practice()
            flash("success", "Practice skipped.")
        except EngineError as exc:
            flash("error", str(exc))
        st.rerun()


def study_link_panel(study_id: str) -> None:
    """The study's anonymous link (`?study=<id>&join=<key>`, online panels): open, close, renew."""
    eng = context.db_engine()
    now = context.now()
    link = study_links.get_study_link(eng, study_id)
    st.markdown("**Anonymous study link** (online panels): each visitor is registered on arrival with "
                "a counterbalanced order and a code W…; the console lists them like the others.")
    if link is None:
        if st.button("Create and open the study link", key="link-open"):
            study_links.open_study_link(eng, study_id, now=now)
            st.rerun()
        return
    url = links.study_link(study_id, link.join_key, base_url())
    st.code(url, language=None)
    st.caption(f"{'Open' if link.open else 'Closed'} · {link.joined} joined through it · changed "
               f"{link.changed_at:%Y-%m-%d %H:%M} UTC")
    c1, c2 = st.columns(2)
    if link.open and c1.button("Close the link", key="link-close"):
        study_links.close_study_link(eng, study_id, now=now)
        st.rerun()
    if not link.open and c1.button("Open the link", key="link-open"):
        study_links.open_study_link(eng, study_id, now=now)
        st.rerun()
    if c2.button("New link (the old one stops working)", key="link-renew"):
        study_links.new_study_link(eng, study_id, now=now)
        st.rerun()


def data_tools(study_id: str) -> None:
    """Export CSV and the report, for the study picked above or every study in the database."""
    url = context.db_url()
    scope = st.radio("Data of", [f"this study ({study_id})", "every study"], horizontal=True, key="data_scope")
    study: Optional[str] = study_id if scope.startswith("this study") else None
    name = study or "all"
    c1, c2 = st.columns(2)
    if c1.button("Export CSV", key="export"):
        try:
            with tempfile.TemporaryDirectory() as tmp:
                paths = export_csv(url, tmp, study=study)
                buf = io.BytesIO()
                with zipfile.ZipFile(buf, "w") as z:
                    for p in paths:
                        z.write(p, Path(p).name)
            st.session_state["export_zip"] = (name, buf.getvalue())
            event_log.log_event(context.db_engine(), "export", f"{len(paths)} files", payload={"study": study},
                                now=context.now())
        except ValueError as exc:
            st.error(f"The export failed: {exc}")
    if "export_zip" in st.session_state:
        zname, data = st.session_state["export_zip"]
        c1.download_button(f"Download export of {zname} (zip)", data, f"pecan_study_export_{zname}.zip",
                           key="export_dl")
    if c2.button("Build report", key="report"):
        try:
            from analysis.report import build_report  # heavy (statistics, figures): only when asked

            out = Path(tempfile.mkdtemp(prefix="pecan_report_"))
            html = build_report(db_url=url, out_dir=out, study=study, domains=study_domains())
            st.session_state["report_html"] = (name, Path(html).read_bytes())
            event_log.log_event(context.db_engine(), "report", str(html), payload={"study": study}, now=context.now())
        except Exception as exc:
            st.error(f"The report could not be built: {exc}")
            event_log.log_event(context.db_engine(), "error", f"report failed: {exc}", payload={"reason": "report"},
                                now=context.now())
    if "report_html" in st.session_state:
        rname, data = st.session_state["report_html"]
        c2.download_button(f"Download report of {rname} (HTML)", data, f"report_{rname}.html", key="report_dl")


def render() -> None:
    if st.session_state.pop("clear_cookie", False):
        console_session.write_cookie(None)
    if not login():
        return
    logout_button()
    st.title("Experimenter console")
    studies = available_protocols()
    study_id = st.selectbox("Study", studies, index=console_state.picked_study(studies), key="study")
    protocol = load_protocol(study_id)
    if st.session_state.get("ensured") != study_id:
        enrollment.ensure_study(context.db_engine(), protocol.id, protocol.title, protocol.conditions, now=context.now())
        st.session_state["ensured"] = study_id
    st.caption(protocol.title)
    if protocol.texts is not None and protocol.texts.unfilled:
        st.warning(f"{protocol.path.name}: the participants' texts still have placeholders (FILL IN) in "
                   f"{', '.join(protocol.texts.unfilled)}. Edit the protocol file before a real session.")
    tab_p, tab_live, tab_data = st.tabs(["Participants", "Live progress", "Data"])
    with tab_p:
        register(study_id)
        if "pick_next" in st.session_state:  # set by an action after the picker was drawn
            st.session_state["pick"] = st.session_state.pop("pick_next")  # None: no panel
        table = progress_table(study_id)
        codes = list(table["code"]) if len(table) else []
        console_state.restore_participant(codes)  # a reload: the participant in the address bar
        if st.session_state.get("pick") not in codes + [None]:
            st.session_state.pop("pick", None)
        code: Optional[str] = st.selectbox("Participant", codes, index=len(codes) - 1 if codes else None, key="pick")
        console_state.keep_picks(study_id, code)
        if code:
            participant_panel(study_id, code)
        else:
            show_flash()
        with st.expander("Anonymous study link", expanded=False):
            study_link_panel(study_id)
    with tab_live:
        live(study_id)
    with tab_data:
        data_tools(study_id)


@st.fragment(run_every=LIVE_S)
def live(study_id: str) -> None:
    """Sessions of the study, refreshed every 5 s."""
    table = progress_table(study_id)
    if len(table):
        st.dataframe(table, hide_index=True)
    else:
        st.info("No participants yet.")
