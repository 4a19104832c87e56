"""The participant-facing texts of a protocol: consent (with contacts), debrief, completion.

A protocol file holds, besides the study design (`study.protocols.schema`):

    consent:
      text: |                     # the information sheet shown before anything is recorded
        You are invited to ...
      investigator: {name: ..., email: ..., phone: ...}      # phone optional
      ethics_board: {name: ..., approval: ..., email: ...}   # approval number required
      decline_text: ...           # optional: the thank-you page after "I do not consent"
    debrief: |                    # shown on the last page
      ...
    completion:                   # optional (null): for online panels
      code: ABC123                # shown on the last page
      redirect_url: https://...   # a "return to the panel" button on the last page

`parse_texts` checks every field (ValueError naming the file and the field). A value that still
starts with `FILL IN` (the shipped files' placeholders for the investigator and the ethics board)
is accepted but listed in `Texts.unfilled`: the console warns until the experimenter edits it.
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass
from typing import Any, Callable, Optional
from urllib.parse import urlsplit

PLACEHOLDER = "FILL IN"
DEFAULT_DECLINE = ("You chose not to take part. Nothing more will be recorded, and nothing you have "
                   "not already seen will be asked of you. Thank you for your time; you can close this page.")
_CODE = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
_EMAIL = re.compile(r"^[^@\s]+@[^@\s]+$")
MAX_TEXT = 20_000  # characters of one text (the consent sheet is a page or two)


@dataclass(frozen=True)
class Contact:
    """Someone a participant can write to: the investigator or the ethics board."""

    name: str
    email: str
    phone: Optional[str] = None
    approval: Optional[str] = None  # ethics board: the approval (protocol) number

    def lines(self, role: str) -> str:
        """Markdown: "**Investigator:** Dr X, x@y.org, +1 …" (with the approval number if any)."""
        parts = [self.name, self.email] + ([self.phone] if self.phone else [])
        text = f"**{role}:** " + ", ".join(parts)
        if self.approval:
            text += f" (approval number {self.approval})"
        return text


@dataclass(frozen=True)
class Completion:
    """What an online panel needs at the end: a code to paste and/or a URL to return to."""

    code: Optional[str]
    redirect_url: Optional[str]


@dataclass(frozen=True)
class Texts:
    """The consent sheet, contacts, decline page, debrief and completion of one protocol."""

    consent: str
    investigator: Contact
    ethics_board: Contact
    decline: str
    debrief: str
    completion: Optional[Completion]
    unfilled: tuple[str, ...] = ()  # fields still starting with FILL IN

    def contacts_markdown(self) -> str:
        """The two contacts as Markdown lines."""
        return "  \n".join([self.investigator.lines("Investigator"),
                            self.ethics_board.lines("Ethics board")])


Fail = Callable[[str, str], ValueError]


def _text(fail: Fail, raw: Any, field: str, optional: bool = False) -> Optional[str]:
    if raw is None and optional:
        return None
    if not isinstance(raw, str) or not raw.strip():
        raise fail(field, f"must be a non-empty text, got {raw!r}")
    if len(raw) > MAX_TEXT:
        raise fail(field, f"is {len(raw)} characters long; the limit is {MAX_TEXT}")
    if "\x00" in raw:
        raise fail(field, "contains a NUL character")
    return raw.strip()


def _mapping(fail: Fail, raw: Any, field: str) -> dict[str, Any]:
    if not isinstance(raw, dict):
        raise fail(field, f"must be a mapping, got {raw!r}")
    return raw


def _unknown(fail: Fail, raw: dict[str, Any], field: str, allowed: tuple[str, ...]) -> None:
    extra = sorted(str(k) for k in raw if k not in allowed)
    if extra:
        close = difflib.get_close_matches(extra[0], list(allowed), n=1, cutoff=0.6)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise fail(f"{field}.{extra[0]}", f"is not a known field{hint} (allowed: {', '.join(allowed)})")


def _contact(fail: Fail, raw: Any, field: str, board: bool) -> Contact:
    raw = _mapping(fail, raw, field)
    allowed = ("name", "email", "phone") + (("approval",) if board else ())
    _unknown(fail, raw, field, allowed)
    name = _text(fail, raw.get("name"), f"{field}.name")
    email = _text(fail, raw.get("email"), f"{field}.email")
    if not email.startswith(PLACEHOLDER) and not _EMAIL.match(email):
        raise fail(f"{field}.email", f"must be an e-mail address, got {email!r}")
    phone = _text(fail, raw.get("phone"), f"{field}.phone", optional=True)
    approval = _text(fail, raw.get("approval"), f"{field}.approval") if board else None
    return Contact(name, email, phone, approval)


def _url(fail: Fail, raw: Any, field: str) -> str:
    url = _text(fail, raw, field)
    parts = urlsplit(url)
    if parts.scheme not in ("https", "http") or not parts.netloc or any(c.isspace() for c in url):
        raise fail(field, f"must be an http(s) address without spaces, got {url!r}")
    return url


def _completion(fail: Fail, raw: Any) -> Optional[Completion]:
    if raw is None:
        return None
    raw = _mapping(fail, raw, "completion")
    _unknown(fail, raw, "completion", ("code", "redirect_url"))
    code = raw.get("code")
    if code is not None and (not isinstance(code, str) or not _CODE.match(code)):
        raise fail("completion.code", f"must be 1-64 letters, digits, '-' or '_', got {code!r}")
    url = None if raw.get("redirect_url") is None else _url(fail, raw["redirect_url"], "completion.redirect_url")
    if code is None and url is None:
        raise fail("completion", "must give a code and/or a redirect_url (or be null)")
    return Completion(code, url)


def parse_texts(fail: Fail, data: dict[str, Any]) -> Texts:
    """The texts of a raw protocol mapping; `fail(field, problem)` builds the ValueError."""
    if "consent" not in data:
        raise fail("consent", "is missing (the consent text, investigator and ethics_board)")
    raw = _mapping(fail, data["consent"], "consent")
    _unknown(fail, raw, "consent", ("text", "investigator", "ethics_board", "decline_text"))
    consent = _text(fail, raw.get("text"), "consent.text")
    investigator = _contact(fail, raw.get("investigator"), "consent.investigator", board=False)
    board = _contact(fail, raw.get("ethics_board"), "consent.ethics_board", board=True)
    decline = _text(fail, raw.get("decline_text"), "consent.decline_text", optional=True) or DEFAULT_DECLINE
    if "debrief" not in data:
        raise fail("debrief", "is missing (the text shown on the last page)")
    debrief = _text(fail, data["debrief"], "debrief")
    completion = _completion(fail, data.get("completion"))
    unfilled = tuple(
        field for field, value in (
            ("consent.text", consent), ("consent.investigator.name", investigator.name),
            ("consent.investigator.email", investigator.email), ("consent.ethics_board.name", board.name),
            ("consent.ethics_board.email", board.email), ("consent.ethics_board.approval", board.approval),
            ("debrief", debrief))
        if value and value.startswith(PLACEHOLDER)
    )
    return Texts(consent, investigator, board, decline, debrief, completion, unfilled)
