"""Descriptions of every exported column, for the data dictionary (`data_dictionary.csv`).

Units follow `db.models`: driving styles in km/h (style_1) and ft (style_2), robot styles in cm
(style_1); times are UTC (ISO 8601 in the CSV files); decision times in milliseconds.
A test checks that every column of the schema is described here (or deliberately not exported).
"""

from __future__ import annotations

# columns kept out of exports: secrets that would let anyone resume a participant's session
# (and the anonymous study link's key, which would let anyone enroll)
NOT_EXPORTED = {("sessions", "token"), ("study_links", "join_key")}

_ID = "row id (primary key)"
# how db.export writes free text that a spreadsheet would run as a formula
_ESCAPED = ("; in the CSV a text starting with = + - @ tab, CR or ' has one ' prefixed "
            "(spreadsheet formulas neutralised; load_csv_export removes it)")
_STYLE_1 = "driving: maximum speed, km/h; robot: distance kept from the user, cm"
_STYLE_2 = "driving: minimum bumper-to-bumper distance, ft; robot: empty"

DESCRIPTIONS: dict[str, dict[str, str]] = {
    "studies": {
        "id": "study id: robot (Study 1), driving (Study 2) or followup",
        "title": "human-readable title of the study",
        "conditions": "JSON list of the method ids compared (the counterbalanced conditions)",
        "protocol_version": "version of the protocol file the study ran with",
        "created_at": "when the study was first registered in this database (UTC)",
    },
    "participants": {
        "id": _ID,
        "code": "pseudonymous participant code (unique; no names or e-mail addresses are stored)",
        "created_at": "when the participant was registered (UTC)",
        "withdrawn": "true if the participant withdrew (rows kept, excluded from analysis)",
        "withdrawn_at": "when the participant withdrew (UTC); empty if not withdrawn",
        "notes": "experimenter notes" + _ESCAPED,
    },
    "sessions": {
        "id": _ID,
        "participant_id": "participants.id of the participant",
        "study_id": "studies.id of the study",
        "enrollment_index": "0-based enrollment rank within the study (withdrawn ones included)",
        "order_index": "index of the counterbalanced order (alternation / balanced Latin square row)",
        "condition_order": "JSON list of the methods in the order this participant uses them",
        "status": "registered, in_progress, completed, withdrawn, or declined (did not consent: "
        "nothing else recorded)",
        "current_step": "engine step id the participant was last at (for resuming)",
        "seed": "seed of the session's random draws (target styles and similar)",
        "created_at": "when the session was created (UTC)",
        "started_at": "when the participant started (UTC)",
        "ended_at": "when the session was completed or withdrawn (UTC)",
        "simulated": "true for simulated participants (pilots), false for people",
    },
    "blocks": {
        "id": _ID,
        "session_id": "sessions.id",
        "method": "method (condition) used in this block, e.g. pecan, segma, aprel",
        "position": "0-based position of the method in the session's condition order",
        "kind": "practice or test",
        "started_at": "when the block started (UTC)",
        "ended_at": "when the block ended (UTC)",
        "skipped": "true if the experimenter skipped this (practice) block",
    },
    "targets": {
        "id": _ID,
        "block_id": "blocks.id",
        "index": "0-based order of the target within the block",
        "task": "task the target is set in (robot); empty = every task at once (driving)",
        "target_style_1": f"target style, first dimension ({_STYLE_1})",
        "target_style_2": f"target style, second dimension ({_STYLE_2})",
        "tolerance_1": "success tolerance on style_1, same units (e.g. 15 km/h)",
        "tolerance_2": "success tolerance on style_2, same units (e.g. 5 ft); empty for robot",
        "attempt_limit": "maximum number of real attempts; empty = no limit",
        "preview_allowed": "true if simulation previews were allowed for this target",
        "status": "open, succeeded or exhausted (attempt limit reached)",
        "created_at": "when the target was shown (UTC)",
        "finished_at": "when the target was closed (UTC)",
    },
    "attempts": {
        "id": _ID,
        "target_id": "targets.id",
        "number": "1-based number of this action on the target (previews and real attempts)",
        "kind": "click (2D canonical space), slider (1D), preview (simulation) or query (APReL)",
        "is_real": "true for a real execution (counts toward the limit), false for a preview",
        "task": "task acted in (robot); empty = all tasks",
        "latent_1": "chosen canonical-space coordinate 1 in [-1, 1] (PECAN/SeGMA)",
        "latent_2": "chosen canonical-space coordinate 2 in [-1, 1]; empty for a 1D slider",
        "query_a": "APReL: pool index of the first trajectory shown",
        "query_b": "APReL: pool index of the second trajectory shown",
        "choice": "APReL: 0 if the first trajectory was preferred, 1 if the second",
        "style_error": "style error of the attempt: driving = Euclidean distance in (km/h, ft) "
        "averaged over tasks; robot = |achieved - target| in cm",
        "task_error": "robot: final position error, cm",
        "success": "true if the attempt reached the target within tolerance",
        "shown_at": "SERVER clock: when the server first sent this attempt's page (UTC)",
        "acted_at": "SERVER clock: when the server recorded the action (UTC)",
        "decision_time_ms": "time from the stimulus on screen to acting, milliseconds; from the browser's "
        "clock (browser_acted_ms - browser_shown_ms) when the page sent both, else from the server's "
        "(acted_at - shown_at); decision_time_source says which",
        "browser_shown_ms": "BROWSER clock: when the stimulus (the page's clips/square) was first painted, "
        "performance.timeOrigin + performance.now() in Unix epoch ms of the participant's computer; "
        "empty if the page sent no time",
        "browser_acted_ms": "BROWSER clock: when the participant pressed (pointer down / Enter), same clock "
        "as browser_shown_ms; empty if the page sent no time",
        "decision_time_source": "browser (decision_time_ms from browser_*_ms), server (from acted_at - "
        "shown_at, which include network and server delays) or given (set by the caller, e.g. the pilot)",
        "action_key": "client-generated id of the action (double submits record one row)",
        "details": "JSON with descriptive extras",
    },
    "attempt_outcomes": {
        "id": _ID,
        "attempt_id": "attempts.id",
        "task": "task the achieved style was measured in",
        "achieved_style_1": f"achieved style, first dimension ({_STYLE_1})",
        "achieved_style_2": f"achieved style, second dimension ({_STYLE_2})",
        "style_error": "style error in this task (driving: Euclidean in (km/h, ft); robot: cm)",
        "task_error": "robot: final position error in this task, cm",
        "within_tolerance": "true if the achieved style is within the target's tolerance",
    },
    "questionnaire_answers": {
        "id": _ID,
        "session_id": "sessions.id",
        "method": "method the item is about, or final for end-of-session questions",
        "item_id": "questionnaire item id",
        "scale": "id of the scale the item belongs to (easy, intuitive, accurate, "
        "easy_without_visuals, prefer, learn; labels and reverse flags in instrument.csv)",
        "value": "answer on the 7-point Likert scale, 1-7, as given (not reverse-scored; items "
        "with reverse = true in instrument.csv are scored 8 - value)",
        "answered_at": "when the answer was saved (UTC)",
    },
    "open_answers": {
        "id": _ID,
        "session_id": "sessions.id",
        "method": "method asked about, or final (asked once at the end of the session)",
        "question_id": "question id (instrument.csv): liked / disliked after each method; with "
        "method = final, preferred_method is THE PREFERENCE QUESTION (text = the chosen method id) "
        "and comments is the closing free-text question",
        "text": "the participant's answer (for preferred_method: a method id)" + _ESCAPED,
        "answered_at": "when the answer was saved (UTC)",
    },
    "study_links": {
        "study_id": "studies.id of the study with an anonymous link (?study=<id>&join=<key>)",
        "open": "true while the link registers new participants; false: it shows 'this study is closed'",
        "created_at": "when the link was made (UTC)",
        "changed_at": "when the link was last opened, closed or renewed (UTC)",
        "joined": "participants registered through this link (a renewed key keeps counting)",
    },
    "analysis_plans": {
        "study_id": "studies.id of the study whose analysis plan this is (pecan-study plan)",
        "plan": "JSON of the protocol's plan section: hypotheses, alpha, correction, sample size, stopping rule",
        "protocol": "JSON of the whole protocol file's content the plan was registered (or amended) with",
        "markdown": "the plan as written by pecan-study plan (Markdown)" + _ESCAPED,
        "plan_hash": "SHA-256 (hex) of markdown: the plan's content hash",
        "protocol_hash": "SHA-256 (hex) of the protocol file's content (canonical JSON of its YAML)",
        "registered_at": "when the plan was (last) registered before enrollment (UTC)",
        "frozen_at": "when the first participant enrolled and the plan was frozen (UTC); empty: not yet",
    },
    "plan_amendments": {
        "id": _ID,
        "study_id": "studies.id of the study",
        "amended_at": "when the change of the frozen plan or protocol was recorded (UTC)",
        "reason": "the experimenter's reason for the change" + _ESCAPED,
        "changes": "JSON list of the protocol fields that changed (plan.alpha, attempt_limit, ...)",
        "old_plan_hash": "plan_hash before the amendment",
        "new_plan_hash": "plan_hash after the amendment",
        "old_protocol_hash": "protocol_hash before the amendment",
        "new_protocol_hash": "protocol_hash after the amendment",
    },
    "events": {
        "id": _ID,
        "session_id": "sessions.id, empty for events outside a session",
        "kind": "event kind, e.g. page_shown, error, withdraw",
        "message": "event message" + _ESCAPED,
        "payload": "JSON with event details",
        "created_at": "when the event happened (UTC)",
    },
}


def describe(table: str, column: str) -> str:
    """The description of a column; KeyError names the missing entry."""
    try:
        return DESCRIPTIONS[table][column]
    except KeyError:
        raise KeyError(f"no data-dictionary description for {table}.{column}") from None


# The dependent variables the report uses (`analysis.dvs`), with their filters; written as
# dv_definitions.csv by `pecan-study db export`. FILTER applies to every DV.
DV_FILTER = (
    "sessions with status completed whose participant is not withdrawn; test blocks only "
    "(practice ignored); targets whose status is not open"
)
DV_COLUMNS = ["name", "label", "unit", "level", "definition", "filter", "source"]
DV_DEFINITIONS: tuple[tuple[str, str, str, str, str, str], ...] = (
    ("attempts", "Attempts per target", "real attempts", "target, then mean per participant x method",
     "number of real attempts (is_real = true: clicks, slider executions, APReL query answers) on "
     "the target; previews do not count; capped by targets.attempt_limit (targets ending "
     "exhausted are right-censored at the cap)", "attempts.is_real, attempts.target_id"),
    ("sim_attempts", "Sim attempts per target", "previews", "target, then mean per participant x method",
     "number of simulation previews (is_real = false) on the target", "attempts.is_real"),
    ("style_error", "Style error (last attempt)", "driving: Euclidean in (km/h, ft); robot: cm",
     "target, then mean per participant x method",
     "attempts.style_error of the target's last real attempt (highest number among is_real); "
     "driving: mean over the tasks of the Euclidean distance of (speed, distance) to the target",
     "attempts.style_error"),
    ("style_error_1", "Style error, dimension 1 (last attempt)", "driving: km/h (speed); robot: cm",
     "target, then mean per participant x method",
     "|achieved_style_1 - target_style_1| of the last real attempt, mean over its tasks",
     "attempt_outcomes.achieved_style_1, targets.target_style_1"),
    ("style_error_2", "Style error, dimension 2 (last attempt)", "driving: ft (distance)",
     "target, then mean per participant x method",
     "|achieved_style_2 - target_style_2| of the last real attempt, mean over its tasks; "
     "driving only", "attempt_outcomes.achieved_style_2, targets.target_style_2"),
    ("task_error", "Task error (last attempt)", "cm", "target, then mean per participant x method",
     "attempts.task_error of the last real attempt (robot: final position error)",
     "attempts.task_error"),
    ("success", "Success rate", "fraction of targets", "target (0/1), then mean per participant x method",
     "1 if the target ended succeeded (reached within tolerance before the attempt limit), else 0",
     "targets.status"),
    ("at_cap", "Target at the attempt cap", "0/1", "target",
     "1 if the target ended exhausted: attempt limit reached without success (censored count)",
     "targets.status, targets.attempt_limit"),
    ("period", "Period", "1, 2, ...", "participant x method",
     "1-based position of the method in the participant's order (blocks.position + 1)",
     "blocks.position"),
    ("scale score", "Questionnaire scale", "1-7", "participant x method",
     "mean of the scale's items after reverse scoring (8 - value where reverse = true); "
     "questionnaires missing an item of the scale are left out of that scale",
     "questionnaire_answers, instrument.csv"),
    ("preference", "Stated preference", "method id", "participant",
     "open_answers.text where method = final and question_id = preferred_method",
     "open_answers"),
)


def dv_definitions() -> list[dict[str, str]]:
    """The DV definitions as rows (columns `DV_COLUMNS`)."""
    return [dict(zip(DV_COLUMNS, (*row[:5], DV_FILTER, row[5]))) for row in DV_DEFINITIONS]
