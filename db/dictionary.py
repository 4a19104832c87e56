"""Descriptions of every exported column, for the data dictionary (`data_dictionary.csv`).

Units follow `db.models`: driving styles in km/h (style_1) and ft (style_2), robot styles in cm
(style_1); times are UTC (ISO 8601 in the CSV files); decision times in milliseconds.
A test checks that every column of the schema is described here (or deliberately not exported).
"""

from __future__ import annotations

# columns kept out of exports: secrets that would let anyone resume a participant's session
NOT_EXPORTED = {("sessions", "token")}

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
        "status": "registered, in_progress, completed or withdrawn",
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
        "shown_at": "when the stimulus of this attempt was shown (UTC)",
        "acted_at": "when the participant acted (UTC)",
        "decision_time_ms": "time from shown to acting, milliseconds",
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
        "scale": "scale the item belongs to (Easy, Intuitive, Accurate, ...)",
        "value": "answer on the 7-point Likert scale, 1-7, as given (not reverse-scored)",
        "answered_at": "when the answer was saved (UTC)",
    },
    "open_answers": {
        "id": _ID,
        "session_id": "sessions.id",
        "method": "method asked about, or final",
        "question_id": "open question id",
        "text": "the participant's answer" + _ESCAPED,
        "answered_at": "when the answer was saved (UTC)",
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
