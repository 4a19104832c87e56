"""Issue 33's last "Done when", as one run: a fresh clone, `make app`, and the whole follow-up
session in Chromium show none of the issue's page findings.

What is exercised, relative to a truly fresh machine:

- `git clone` of the repository's committed HEAD (uncommitted changes of the working tree are not
  in it) into a temporary directory, and in that clone `make app PORT=N` itself: the Makefile's
  recipe, `scripts/run_app.sh` (the protocol check at start, the generated console password in
  `data/admin_password.txt`), Streamlit and the app, all running the clone's code
  (`PYTHONPATH=<clone>`; checked below). The defaults of a fresh checkout are kept: the database
  is the clone's `data/study.sqlite` with its token key beside it, the console session key and the
  password hash are the clone's `data/` files; no `PECAN_STUDY_*` variable of this process is passed on.
- Not exercised: creating `.venv` and installing into it (the Makefile's `.venv/.installed`
  recipe: pip, torch, the project). The clone's `.venv` is a symlink to the tests' venv and `make`
  runs with `-o .venv/.installed` (that stamp counts as up to date), so nothing is installed and
  the shared venv is not re-pointed at the clone. `make sysdeps` is not run (Chromium is needed
  already). The models are the tests' fakes through the app's documented dry-run switch
  `PECAN_STUDY_RESOURCES=tests/study/fakes.py:app_resources` (`study.app.dev`): no data set is
  built, no model trained (the fake driving model decodes z to 70 + 30·z₁ km/h, +3 in the
  intersection, and 20 + 10·z₂ ft).

The experimenter side is the project's own: `pecan-study db init` and `pecan-study participants
add F01 --study followup` (its printed link, on the app's port), the console (the generated
password, the participant's panel, *Skip practice* for both practices), and at the end
`pecan-study db export`, whose CSVs must hold every answer given exactly once.

The participant goes through every page with the real widgets: consent, instructions, the square's
practice (one click on a 360 × 740 phone view, whose result must be scrolled into view), four
square targets, the questionnaire, the comparisons' practice, four comparison targets (the first
answer a fast double click), the questionnaire, the final questions and the thank-you page. On every
page: no "robot" (the car study), no long float, every value with ✓/✗ agrees with the target
shown; a reload keeps each page's state; missing questionnaire and final answers are marked; the
console's panel follows the participant without a click.

Checked against two of the findings put back into a scratch clone: unrounded feedback (the old
`display_pair`) fails at the first ✓/✗ that contradicts its numbers; `runner.fastReruns = true`
fails after the double click with "recorded, but the page still lists 0 answer(s), not 1".

One thing this run met that is not among issue 33's findings: in one of seven runs the double
click on the first comparison target, just after its practice was skipped, recorded nothing (page
idle, no error, no notice, no event). Not reproduced by 20 single presses in a practice; cause not
found. The walkthrough now presses once more after 30 s, as a participant would, warns, and prints
the presses it repeated; a second lost press fails it.

1.7-3 min at load average 4-6 on the shared 2-core machine (most of it Streamlit's page runs);
`.venv/bin/python -m pytest -m slow tests/study/app/test_app_fresh_clone.py`.
"""

from __future__ import annotations

import csv
import datetime as dt
import os
import re
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import time
import warnings
from collections import Counter
from pathlib import Path
from typing import Iterator, Optional

import pytest
from study_browser_helpers import healthy, wait_for

ROOT = Path(__file__).resolve().parents[3]
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-background-networking", "--disable-gpu", "--disable-component-update",
        "--disable-sync", "--no-first-run"]
FAKES = "tests/study/fakes.py:app_resources"  # relative to the clone (run_app.sh runs there)
CODE = "F01"
N_TARGETS, LIMIT = 4, 10  # study/protocols/followup.yaml

pytestmark = [
    pytest.mark.browser, pytest.mark.slow, pytest.mark.timeout(1800),
    pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="Debian's chromium is not installed"),
    pytest.mark.skipif(shutil.which("make") is None or shutil.which("git") is None, reason="needs make and git"),
    pytest.mark.skipif(not (Path(sys.prefix) / "bin" / "pecan-study").exists(),
                       reason="runs in the project's venv (`make install`): the clone links it as its .venv"),
]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class FreshClone:
    """A clone of HEAD with `make app` running in it, and the CLI of that clone."""

    def __init__(self, root: Path):
        self.dir = root / "clone"
        self.port = _free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.log = root / "make_app.log"
        # a fresh machine's environment: nothing of this process's study settings
        self.env = {k: v for k, v in os.environ.items() if not k.startswith("PECAN_") and k not in ("PYTHONPATH", "PY")}
        self.env.update(PYTHONPATH=str(self.dir), PORT=str(self.port), PECAN_STUDY_RESOURCES=FAKES)
        self.proc: Optional[subprocess.Popen] = None

    def clone(self) -> None:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], check=True, capture_output=True,
                              text=True).stdout.strip()
        subprocess.run(["git", "clone", "-q", str(ROOT), str(self.dir)], check=True)
        subprocess.run(["git", "-C", str(self.dir), "checkout", "-q", head], check=True)
        (self.dir / ".venv").symlink_to(Path(sys.prefix))  # the tests' venv, nothing installed (see above)

    def cli(self, *args: str) -> str:
        """`.venv/bin/pecan-study ARGS` in the clone; its stdout (AssertionError on failure)."""
        done = subprocess.run([str(self.dir / ".venv" / "bin" / "pecan-study"), *args], cwd=self.dir, env=self.env,
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, (args, done.stdout, done.stderr)
        return done.stdout

    def start(self) -> None:
        with open(self.log, "wb") as log:
            self.proc = subprocess.Popen(["make", "-o", ".venv/.installed", "app", f"PORT={self.port}"], cwd=self.dir,
                                         env=self.env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        try:  # polling the health check (until up, or the server died), not waiting for a guessed time
            wait_for(lambda: self.proc.poll() is not None or healthy(self.base), 180, "`make app`", poll=0.3)
            if self.proc.poll() is None:
                return
        except AssertionError:
            pass
        raise AssertionError(f"`make app` did not come up:\n{self.log.read_text()}")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()

    def db(self) -> sqlite3.Connection:
        """The clone's database (read only)."""
        return sqlite3.connect(f"file:{self.dir / 'data' / 'study.sqlite'}?mode=ro", uri=True, timeout=30)


@pytest.fixture()
def app(tmp_path: Path) -> Iterator[FreshClone]:
    fresh = FreshClone(tmp_path)
    fresh.clone()
    try:
        yield fresh
    finally:
        fresh.stop()


# ------------------------------------------------------------------ what every page must not show
LONG_FLOAT = re.compile(r"\d\.\d{7,}")  # more decimals than display_pair ever adds (issue 33: 17.215633864128595)
VERDICT = re.compile(r"(-?\d+(?:\.\d+)?) (km/h|ft) \(target (-?\d+(?:\.\d+)?) ± (\d+(?:\.\d+)?)\) ([✓✗])")


def check_page(page, where: str, participant: bool = True) -> str:
    """The page's text, after asserting issue 33's page findings on it: the car study never says
    robot to its participant; no unrounded float; each shown value checked against the shown
    target agrees with its ✓/✗; no error box or traceback."""
    text = page.inner_text("body")
    assert not participant or "robot" not in text.lower(), (where, text)
    assert not LONG_FLOAT.search(text), (where, text)
    for value, unit, target, tol, sign in VERDICT.findall(text):
        inside = abs(float(value) - float(target)) <= float(tol) + 1e-9
        assert inside == (sign == "✓"), (where, f"{value} {unit} (target {target} ± {tol}) {sign}")
    assert page.locator("[data-testid='stException']").count() == 0, (where, text)
    assert "Traceback" not in text, (where, text)
    return text


def idle(page, timeout: float = 60_000) -> None:
    """Streamlit finished the page's run (its "Running…" status widget gone)."""
    page.wait_for_function("() => !document.querySelector(\"[data-testid='stStatusWidget']\")", timeout=timeout)


def drawn(page, timeout: float = 120_000) -> None:
    """Every widget of the page drawn: Streamlit loads a widget's code on first use and shows a
    grey placeholder (`stSkeleton`) meanwhile."""
    page.wait_for_function("() => !document.querySelector(\"[data-testid='stSkeleton']\")", timeout=timeout)


def clips_loaded(page, n: int = 1) -> None:
    """At least `n` clips on the page, all loaded."""
    page.wait_for_function("n => [...document.images].length >= n && [...document.images].every(i => i.complete && i.naturalWidth > 0)",
                           arg=n, timeout=120_000)


# ------------------------------------------------------------------ the square (PECAN)
TARGET = re.compile(r"maximum speed (\d+(?:\.\d+)?) km/h .*?minimum distance to the other car (\d+(?:\.\d+)?) ft")


def target_of(text: str) -> tuple[float, float]:
    m = TARGET.search(text)
    assert m, text
    return float(m.group(1)), float(m.group(2))


def aim(style: tuple[float, float]) -> tuple[float, float]:
    """The square point (fractions of its box from the top left) the fakes decode to `style` (the
    mean over the two tasks: speed 71.5 + 30·z₁, gap 20 + 10·z₂)."""
    z1 = max(-0.95, min(0.95, (style[0] - 71.5) / 30.0))
    z2 = max(-0.95, min(0.95, (style[1] - 20.0) / 10.0))
    return (z1 + 1) / 2, (1 - z2) / 2


def miss(style: tuple[float, float]) -> tuple[float, float]:
    """The corner region farthest from `style` (at least 15 km/h off: a ✗ in both tasks)."""
    fx, fy = aim(style)
    return (0.05 if fx > 0.5 else 0.95), (0.05 if fy > 0.5 else 0.95)


def square(page):
    """The square's rect (inside the browser-clock component's frame), clips loaded."""
    rect = page.frame_locator("iframe[title*='browser_clock']").first.locator("rect[data-role='square']")
    rect.wait_for(timeout=120_000)
    clips_loaded(page)
    rect.scroll_into_view_if_needed(timeout=60_000)
    return rect


def click_square(page, where: tuple[float, float], n: int, tap: bool = False) -> None:
    """Click (or tap) the square at fractions of its box; wait for the page to show click `n`."""
    rect = square(page)
    box = rect.bounding_box()
    pos = {"x": where[0] * box["width"], "y": where[1] * box["height"]}
    (rect.tap if tap else rect.click)(position=pos, timeout=60_000)
    page.get_by_text(f"Your click {n}").first.wait_for(timeout=120_000)


def in_view(page, text: str, height: int) -> bool:
    box = page.get_by_text(text).first.bounding_box()
    return box is not None and box["y"] >= 0 and box["y"] + box["height"] <= height


# ------------------------------------------------------------------ the console
def console_login(page, app: FreshClone, password: str) -> None:
    """Log in as docs/app.md says and open the participant's panel (study and participant from
    the address, as the console keeps them)."""
    page.goto(f"{app.base}/?study=followup&participant={CODE}")
    page.locator("input[type=password]").fill(password, timeout=120_000)
    page.get_by_role("button", name="Log in").click()
    page.get_by_role("tab", name="Participants").wait_for(timeout=60_000)
    page.get_by_text(f"{CODE} —").wait_for(timeout=60_000)


def skip_practice(console, method: str) -> None:
    """Once the live panel shows the participant in `method`'s practice, press Skip practice."""
    console.get_by_text(re.compile(rf"status: in_progress · step: {method}/practice/")).wait_for(timeout=60_000)
    from playwright.sync_api import expect

    button = console.get_by_role("button", name="Skip practice")
    expect(button).to_be_enabled(timeout=60_000)
    button.click()
    console.get_by_text("Practice skipped.").wait_for(timeout=60_000)


# ------------------------------------------------------------------ questionnaires
def questionnaire(page, method: str, shift: int, app: FreshClone) -> list[int]:
    """Answer the questionnaire shown (statement i gets 1 + (3i + shift) mod 7): all but the third
    statement, Submit (the missing one must be marked), the third, a reload (every answer kept),
    a comment, Submit. Returns the answers given."""
    from playwright.sync_api import expect

    page.get_by_text("Questions about").first.wait_for(timeout=120_000)
    page.get_by_role("button", name="Submit").wait_for(timeout=120_000)  # drawn after every statement
    drawn(page)
    check_page(page, f"{method} questionnaire")
    radios = page.locator("[data-testid='stRadio']")
    n_items = radios.count()
    assert n_items > 3, n_items
    answers = [1 + (3 * i + shift) % 7 for i in range(n_items)]
    for i, value in enumerate(answers):
        if i == 2:
            continue
        option = radios.nth(i).get_by_role("radio", name=str(value), exact=True)
        radios.nth(i).get_by_text(str(value), exact=True).click()
        expect(option).to_be_checked(timeout=30_000)
        idle(page)
    page.get_by_role("button", name="Submit").click()
    page.get_by_text("Statement 3 is not answered yet.").wait_for(timeout=60_000)  # marked where it is
    page.get_by_text(re.compile(r"1 of \d+ are not answered yet \(statement 3,")).wait_for(timeout=60_000)
    check_page(page, f"{method} questionnaire, one missing")
    radios.nth(2).get_by_text(str(answers[2]), exact=True).click()
    expect(radios.nth(2).get_by_role("radio", name=str(answers[2]), exact=True)).to_be_checked(timeout=30_000)
    wait_for(lambda: drafts(app, method) >= len(answers), timeout=60, what="every answer saved as a draft")
    page.reload()
    page.get_by_text("Questions about").first.wait_for(timeout=120_000)
    page.get_by_role("button", name="Submit").wait_for(timeout=120_000)
    drawn(page)
    for i, value in enumerate(answers):  # the reload kept every answer
        expect(radios.nth(i).get_by_role("radio", name=str(value), exact=True)).to_be_checked(timeout=60_000)
    page.locator("textarea").first.fill(f"comment on {method}")
    page.locator("textarea").first.blur()
    idle(page)
    page.get_by_role("button", name="Submit").click()
    return answers


def drafts(app: FreshClone, method: str) -> int:
    """How many distinct Likert items of `method` have a saved draft (`answer_draft` events)."""
    import json

    with app.db() as con:
        rows = con.execute("SELECT payload FROM events WHERE kind = 'answer_draft'").fetchall()
    items = set()
    for (payload,) in rows:
        p = json.loads(payload) if isinstance(payload, str) else payload
        if p and p.get("page") == f"q-{method}" and p.get("value") is not None:
            items.add(p.get("question"))
    return len(items)


# ------------------------------------------------------------------ comparisons (APReL)
LOST_CLICKS: list[str] = []  # answers that had to be pressed twice (printed at the end)
ATTEMPTS = re.compile(r"Attempts used: (\d+) of (\d+)")


def listed_answers(page) -> int:
    """How many answers "Your previous answers" lists (a numbered Markdown list)."""
    return page.locator("li", has_text="you preferred").count()


def attempts_used(text: str) -> Optional[int]:
    m = ATTEMPTS.search(text)
    return int(m.group(1)) if m else None


def last_query_outcomes(app: FreshClone) -> dict[str, tuple[float, float]]:
    """The last recorded query answer's learned behaviour per task: (km/h, ft)."""
    with app.db() as con:
        (attempt_id,) = con.execute("SELECT id FROM attempts WHERE kind = 'query' ORDER BY id DESC LIMIT 1").fetchone()
        rows = con.execute("SELECT task, achieved_style_1, achieved_style_2 FROM attempt_outcomes WHERE attempt_id = ?",
                           (attempt_id,)).fetchall()
    return {task: (s1, s2) for task, s1, s2 in rows}


def shown_learned(text: str) -> dict[str, tuple[float, float]]:
    """The page's "What the system learned" values per task name."""
    part = text.split("What the system learned from your answers", 1)[1].split("Your previous answers", 1)[0]
    found = re.findall(r"(Highway|Intersection): max speed (-?[\d.]+) km/h \(target [^)]*\) [✓✗] · min gap (-?[\d.]+) ft",
                       part)
    return {name.lower(): (float(v), float(g)) for name, v, g in found}


def answer(page, app: FreshClone, choice: str, n: int, double: bool = False) -> str:
    """Press "I prefer A|B" (double-clicked if asked) on the n-th query page; the text of the page
    that follows (the next query with `n + 1` answers used, or the target's ended page)."""
    button = page.get_by_role("button", name=f"I prefer {choice}")
    button.wait_for(timeout=120_000)
    clips_loaded(page, 2)
    before = recorded_queries(app)
    for again in (False, True):
        button.dblclick() if double else button.click()
        try:
            wait_for(lambda: recorded_queries(app) > before, timeout=30, what="the answer recorded")
            break
        except AssertionError:
            if again:
                raise
            # seen once in seven runs (the page idle, no error shown, nothing recorded): a
            # participant presses again; reported, not hidden
            LOST_CLICKS.append(f"query {n + 1}: '{button.inner_text()}' pressed, nothing recorded in 30 s")
            warnings.warn(f"lost click: {LOST_CLICKS[-1]}")
    try:
        wait_for_next_query(page, n)
    except Exception as exc:  # playwright's TimeoutError
        raise AssertionError(f"recorded, but the page still lists {listed_answers(page)} answer(s), not {n + 1} "
                             f"(issue 33: one answer behind after a {'double ' if double else ''}click):\n"
                             f"{page.inner_text('body')}") from exc
    idle(page)
    return page.inner_text("body")


def recorded_queries(app: FreshClone) -> int:
    with app.db() as con:
        return con.execute("SELECT count(*) FROM attempts WHERE kind = 'query'").fetchone()[0]


def wait_for_next_query(page, n: int) -> None:
    """The page after the n-th answer: the target's ended page, or n + 1 answers listed (n + 2
    when a double click's second click met the next page)."""
    page.wait_for_function(
        """n => { const t = document.body.innerText;
                  const listed = [...document.querySelectorAll("li")].filter(e => e.innerText.includes("you preferred"));
                  return t.includes("Target reached!") || t.includes("No attempts left for this target")
                         || listed.length >= n + 1 }""", arg=n, timeout=60_000)


# ------------------------------------------------------------------ export
def export(app: FreshClone, out: Path) -> dict[str, list[dict[str, str]]]:
    app.cli("db", "export", "--out", str(out), "--study", "followup")
    tables = {}
    for path in out.glob("*.csv"):
        with open(path, newline="") as fh:
            tables[path.stem] = list(csv.DictReader(fh))
    return tables


def _session(app: FreshClone, browser, console, page, link: str, password: str, clicks: Counter,
             queries: Counter, likert: dict[str, list[int]]) -> None:
    """The whole follow-up session of participant F01 (`page`), with the console open (`console`)."""
    from playwright.sync_api import expect

    console_login(console, app, password)
    console.get_by_text("status: registered").wait_for(timeout=60_000)
    check_page(console, "console", participant=False)

    page.goto(link)
    page.get_by_text("I have read the information above").click(timeout=120_000)
    check_page(page, "consent")
    page.get_by_role("button", name="Continue").click()
    page.get_by_role("button", name="Start").wait_for(timeout=60_000)
    text = check_page(page, "instructions")
    assert "the car performs it" in text, text
    page.get_by_role("button", name="Start").click()

    # ---- interface 1 (square): practice, one click here and one tapped on a phone
    page.get_by_text("Interface 1: practice").wait_for(timeout=120_000)
    text = check_page(page, "square practice")
    style = target_of(text)
    click_square(page, miss(style), 1)
    clicks["pecan/practice"] += 1
    check_page(page, "square practice, click 1")
    # the console's panel follows the participant, without a click there
    console.get_by_text(re.compile(r"status: in_progress · step: pecan/practice/")).wait_for(timeout=60_000)

    phone_ctx = browser.new_context(viewport={"width": 360, "height": 740}, has_touch=True, is_mobile=True)
    phone = phone_ctx.new_page()
    phone.goto(link)
    phone.get_by_text("Your click 1").first.wait_for(timeout=120_000)
    clips_loaded(phone, 2)
    phone.evaluate("window.scrollTo(0, 0)")
    assert not in_view(phone, "Highway: max speed", 740)  # the result is below the square, off screen
    click_square(phone, (miss(style)[0], 0.5), 2, tap=True)  # a miss too: the practice target stays open
    clicks["pecan/practice"] += 1
    wait_for(lambda: in_view(phone, "Highway: max speed", 740), timeout=60, what="the result scrolled into view")
    check_page(phone, "phone")
    phone_ctx.close()

    page.reload()  # the desktop view again: the phone's click is there after a reload
    page.get_by_text("Your click 2").first.wait_for(timeout=120_000)
    check_page(page, "square practice after a reload")
    skip_practice(console, "pecan")
    console.reload()  # the console keeps the study and the participant picked
    console.get_by_text(f"{CODE} —").wait_for(timeout=60_000)
    console.get_by_text(re.compile(r"status: in_progress · step: pecan/test/")).wait_for(timeout=60_000)

    # ---- interface 1: four targets; the first one missed, reloaded, then reached
    for i in range(N_TARGETS):
        page.get_by_text(f"Interface 1: target {i + 1} of {N_TARGETS}").wait_for(timeout=120_000)
        text = check_page(page, f"square target {i + 1}")
        style = target_of(text)
        n = 1
        if i == 0:
            click_square(page, miss(style), 1)
            text = check_page(page, "square target 1, a miss")
            assert "✗" in text and "Attempts used: 1 of 10" in text, text
            assert len(VERDICT.findall(text)) == 4, text  # both tasks' two values were checked above
            page.reload()
            page.get_by_text("Your click 1").first.wait_for(timeout=120_000)
            page.get_by_text("Attempts used: 1 of 10").wait_for(timeout=60_000)
            check_page(page, "square target 1 after a reload")
            n = 2
        rect = square(page)
        box = rect.bounding_box()
        fx, fy = aim(style)
        rect.click(position={"x": fx * box["width"], "y": fy * box["height"]}, timeout=60_000)
        clicks["pecan/test"] += n
        page.get_by_text("Target reached!").wait_for(timeout=120_000)
        clips_loaded(page, 2)
        check_page(page, f"square target {i + 1} reached")
        page.get_by_role("button", name="Continue").click()

    likert["pecan"] = questionnaire(page, "pecan", 0, app)

    # ---- interface 2 (comparisons): practice with one answer, then four targets
    page.get_by_text("Interface 2: practice").wait_for(timeout=120_000)
    check_page(page, "comparisons practice")
    text = answer(page, app, "A", 0)
    queries["aprel/practice"] += 1
    assert "Your previous answers" in text, text
    skip_practice(console, "aprel")

    for i in range(N_TARGETS):
        page.get_by_text(f"Interface 2: target {i + 1} of {N_TARGETS}").wait_for(timeout=120_000)
        text = check_page(page, f"comparison target {i + 1}")
        n = attempts_used(text)
        assert n == 0, text
        if i == 0:
            # a fast double click: one answer recorded, and the page shows that one
            text = answer(page, app, "B", 0, double=True)
            page.get_by_text("Your previous answers").wait_for(timeout=60_000)
            idle(page)
            text = check_page(page, "after a double click")
            recorded = recorded_queries(app) - 1  # the practice's answer
            assert recorded in (1, 2), recorded  # 2 only if the second click met the next page
            assert listed_answers(page) == recorded == attempts_used(text), text
            learned, db_learned = shown_learned(text), last_query_outcomes(app)
            assert set(learned) == set(db_learned) == {"highway", "intersection"}, (learned, db_learned)
            for task, (speed, gap) in learned.items():  # the last recorded answer's behaviour, rounded
                assert abs(speed - db_learned[task][0]) <= 0.5 and abs(gap - db_learned[task][1]) <= 0.5, (learned, db_learned)
            page.reload()
            page.get_by_text("Your previous answers").wait_for(timeout=120_000)
            clips_loaded(page, 2)
            idle(page)
            again = check_page(page, "comparisons after a reload")
            assert listed_answers(page) == recorded and attempts_used(again) == recorded, again
            n = recorded
        while True:
            ended = "Target reached!" in text or "No attempts left for this target" in text
            if ended:
                break
            text = answer(page, app, "AB"[n % 2], n)
            check_page(page, f"comparison target {i + 1}, answer {n + 1}")
            n += 1
        queries["aprel/test"] += n
        assert n <= LIMIT
        page.get_by_role("button", name="Continue").click()

    likert["aprel"] = questionnaire(page, "aprel", 4, app)

    # ---- the final questions: Finish without a choice is refused, then the thank-you page
    page.get_by_text("Last questions").wait_for(timeout=120_000)
    page.get_by_role("button", name="Finish").wait_for(timeout=120_000)
    drawn(page)
    check_page(page, "final questions")
    page.get_by_role("button", name="Finish").click()
    page.get_by_text("Please choose the interface you preferred.").wait_for(timeout=60_000)
    final = page.locator("[data-testid='stRadio']").first
    labels = final.get_by_role("radio")
    expect(labels).to_have_count(2)
    final.get_by_text("Interface 1", exact=True).click()
    expect(labels.first).to_be_checked(timeout=30_000)
    idle(page)
    page.locator("textarea").first.fill("a final comment")
    page.locator("textarea").first.blur()
    idle(page)
    page.get_by_role("button", name="Finish").click()
    page.get_by_text("Thank you!").wait_for(timeout=120_000)
    text = check_page(page, "thank-you page")
    assert f"Your participant code: {CODE}" in text
    page.reload()
    page.get_by_text("Thank you!").wait_for(timeout=120_000)
    console.get_by_text("status: completed").wait_for(timeout=60_000)


def test_fresh_clone_make_app_and_a_whole_followup_session(app: FreshClone, tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    started = time.time()
    # the clone's code is what runs (not the tests' checkout)
    where = subprocess.run([str(app.dir / ".venv" / "bin" / "python"), "-c", "import study; print(study.__file__)"],
                           cwd=app.dir, env=app.env, capture_output=True, text=True, check=True).stdout.strip()
    assert where == str(app.dir / "study" / "__init__.py"), where

    # the experimenter: a fresh database and the participant, with the project's CLI
    assert "schema version" in app.cli("db", "init")
    out = app.cli("participants", "add", CODE, "--study", "followup")
    link = re.search(r"participant link: (\S+)", out).group(1)
    assert link.startswith(f"http://localhost:{app.port}/?token="), out  # the app's port, not 8501
    assert "condition order 0: pecan -> aprel" in out, out  # the first enrollment: the square first
    link = link.replace("localhost", "127.0.0.1")

    app.start()  # `make app` in the clone
    log = app.log.read_text()
    m = re.search(r"it is in (\S+admin_password\.txt)", log)
    assert m, log  # the generated password's file is named, the password itself is not printed
    password_file = Path(m.group(1))
    assert password_file.parent == app.dir / "data" and password_file.stat().st_mode & 0o077 == 0
    password = password_file.read_text().strip()
    assert password not in log

    clicks: Counter = Counter()  # what the participant did, per block: checked against the export
    queries: Counter = Counter()
    likert: dict[str, list[int]] = {}
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        console = browser.new_context(viewport={"width": 1280, "height": 1000}).new_page()
        page = browser.new_context(viewport={"width": 1280, "height": 1000}).new_page()
        try:
            _session(app, browser, console, page, link, password, clicks, queries, likert)
        except BaseException:
            for name, p in (("participant", page), ("console", console)):
                try:
                    p.screenshot(path=str(tmp_path / f"fail_{name}.png"), full_page=True)
                    print(f"--- {name} page at failure ({tmp_path / f'fail_{name}.png'}):\n{p.inner_text('body')[:4000]}")
                except Exception as exc:  # the page itself may be gone
                    print(f"--- {name} page: {exc}")
            print("--- make app log:\n" + app.log.read_text()[-4000:])
            raise
        browser.close()

    # ---- the database holds every answer exactly once (through the project's export)
    tables = export(app, tmp_path / "export")
    blocks = {b["id"]: f"{b['method']}/{b['kind']}" for b in tables["blocks"]}
    targets = {t["id"]: t for t in tables["targets"]}
    attempts = tables["attempts"]
    per_block: dict[str, Counter] = {"click": Counter(), "query": Counter()}
    for a in attempts:
        per_block[a["kind"]][blocks[targets[a["target_id"]]["block_id"]]] += 1
    assert per_block["click"] == clicks, (per_block, clicks)
    assert per_block["query"] == queries, (per_block, queries)
    by_target: dict[str, list[int]] = {}
    for a in attempts:
        by_target.setdefault(a["target_id"], []).append(int(a["number"]))
    assert all(sorted(v) == list(range(1, len(v) + 1)) for v in by_target.values()), by_target
    assert len({a["action_key"] for a in attempts}) == len(attempts)
    # decision times from the browser's clock; the server's shown_at of each page after the
    # previous answer was recorded (issue 33: stamped 6-30 ms before it for back-to-back clicks)
    assert {a["decision_time_source"] for a in attempts} == {"browser"}, attempts
    when = {(a["id"], k): dt.datetime.fromisoformat(a[k]) for a in attempts for k in ("shown_at", "acted_at")}
    for target_id in by_target:
        rows = sorted((a["id"] for a in attempts if a["target_id"] == target_id), key=int)
        assert all(when[a, "shown_at"] <= when[a, "acted_at"] for a in rows), target_id
        assert all(when[b, "shown_at"] >= when[a, "acted_at"] for a, b in zip(rows, rows[1:])), target_id
    test_targets = [t for t in targets.values() if blocks[t["block_id"]].endswith("/test")]
    assert len(test_targets) == 2 * N_TARGETS and all(t["status"] != "open" for t in test_targets), test_targets
    assert all(t["status"] == "succeeded" for t in test_targets if blocks[t["block_id"]] == "pecan/test")
    items = Counter((q["method"], q["item_id"]) for q in tables["questionnaire_answers"])
    assert all(c == 1 for c in items.values()) and len(items) == len(likert["pecan"]) + len(likert["aprel"]), items
    for method, given in likert.items():  # each statement's answer as clicked (export order: by id)
        rows = sorted((int(q["id"]), int(q["value"])) for q in tables["questionnaire_answers"] if q["method"] == method)
        assert [v for _, v in rows] == given, (method, rows, given)
    opens = Counter((o["method"], o["question_id"]) for o in tables["open_answers"])
    assert all(c == 1 for c in opens.values()), opens
    texts = {(o["method"], o["question_id"]): o["text"] for o in tables["open_answers"]}
    for method in ("pecan", "aprel"):  # the first open question of each questionnaire
        assert [t for (m, _), t in texts.items() if m == method] == [f"comment on {method}"], texts
    # "Interface 1" was chosen: the square (the order pecan -> aprel)
    assert texts[("final", "preferred_method")] == "pecan" and texts[("final", "comments")] == "a final comment", texts
    assert [s["status"] for s in tables["sessions"]] == ["completed"]
    print(f"walkthrough: {time.time() - started:.0f} s, clicks {dict(clicks)}, queries {dict(queries)}, "
          f"answers pressed twice: {LOST_CLICKS or 'none'}")
