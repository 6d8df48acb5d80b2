"""Subject IDs: pseudonymous codes only (2-32 letters, digits, ``_`` or ``-``, with a digit).

A plain name, a date of birth or an e-mail address is refused with the reason,
so that no personal data enters the session database by way of an ID.
"""

from __future__ import annotations

import datetime as _dt
import re

from game.store.errors import SubjectIdError

# the menu's rule (game/ui/screens/main_menu.py): 2-32 characters, starting with a letter or digit
SUBJECT_ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{1,31}")


def _subject_syntax_problem(subject_id: str) -> str | None:
    """Why ``subject_id`` is not 2-32 letters, digits, _ or - (None when it is)."""
    if SUBJECT_ID_PATTERN.fullmatch(subject_id):
        return None
    if not subject_id.strip():
        return "it is empty"
    if any(c.isspace() for c in subject_id):
        return "it contains spaces (it looks like a name)"
    if len(subject_id) > 32:
        return "it is longer than 32 characters"
    if len(subject_id) < 2:
        return "it is shorter than 2 characters"
    return "it contains characters other than letters, digits, _ and - (or starts with _ or -)"


def _valid_date(year: int, month: int, day: int) -> bool:
    try:
        _dt.date(year, month, day)
    except ValueError:
        return False
    return True


def _personal_data_problem(subject_id: str) -> str | None:
    """Why a well-formed ID looks like a name or a date (None when it looks like a code).

    Refused: no digit at all (``Anna``); a word of 4 or more letters with a
    lower-case letter (``Jane``, ``mueller``), or two words of 3 letters with
    one (``Ann_Lee``), since codes use short or capital prefixes (``S``,
    ``P-``, ``CTRL``); a year 1900-2019 (``1985``); a day-month-year or
    year-month-day date, written with separators (``12-05-85``) or as 6 or 8
    digits (``120585``, ``19850512``).
    """
    if not any(c.isdigit() for c in subject_id):
        return "it has no digit (it looks like a name)"
    words = re.findall(r"[A-Za-z]+", re.sub(r"(?<=[a-z])(?=[A-Z])", " ", subject_id))
    for word in words:
        if len(word) >= 4 and any(c.islower() for c in word):
            return f"it contains the word {word!r}, which looks like a name"
    if sum(1 for w in words if len(w) >= 3 and any(c.islower() for c in w)) >= 2:
        return "it contains two words, which look like a first and last name"
    m = re.search(r"(?<!\d)\d{1,4}[-_]\d{1,2}[-_]\d{1,4}(?!\d)", subject_id)
    if m:
        a, b, c = (int(x) for x in re.split(r"[-_]", m.group(0)))
        year_first = _valid_date(a if a > 99 else 1900 + a, b, c)
        if year_first or _valid_date(c if c > 99 else 1900 + c, b, a):
            return f"{m.group(0)!r} looks like a date"
    for run in re.findall(r"\d+", subject_id):
        if len(run) == 4 and 1900 <= int(run) <= 2019:
            return f"{run!r} looks like a year of birth"
        if len(run) == 8 and (
            _valid_date(int(run[:4]), int(run[4:6]), int(run[6:]))
            and 1900 <= int(run[:4]) <= 2099
            or _valid_date(int(run[4:]), int(run[2:4]), int(run[:2]))
            and 1900 <= int(run[4:]) <= 2099
        ):
            return f"{run!r} looks like a date"
        if len(run) == 6 and _valid_date(1900 + int(run[4:]), int(run[2:4]), int(run[:2])):
            return f"{run!r} looks like a date (day, month, year)"
    return None


def _subject_id_error(why: str) -> SubjectIdError:
    return SubjectIdError(
        f"invalid subject ID: {why}. Use a pseudonymous code of 2-32 letters, digits, "
        "_ or - with at least one digit (e.g. S014, P-0042); never a person's name or "
        "birth date, which would leave the lab with every session file and export."
    )


def check_subject_id_syntax(subject_id: object) -> str:
    """Return ``subject_id`` if it is 2-32 letters, digits, ``_`` or ``-``; for looking up
    stored subjects, which may predate the pseudonymity rule of :func:`validate_subject_id`."""
    if not isinstance(subject_id, str):
        raise SubjectIdError(f"subject ID must be a string, got {type(subject_id).__name__}")
    why = _subject_syntax_problem(subject_id)
    if why is not None:
        raise _subject_id_error(why)
    return subject_id


def validate_subject_id(subject_id: object) -> str:
    """Return ``subject_id`` if it is a pseudonymous code, else raise :class:`SubjectIdError`.

    A code is 2-32 letters, digits, ``_`` or ``-``, starts with a letter or
    digit and holds at least one digit (e.g. ``S014``, ``P-0042``), the same
    rule as the menu's, and does not look like a name or a date
    (``Jane_Doe_1985``, ``Anna``, ``S120585``; see ``docs/data-format.md``):
    the store must never hold personal data. Subjects stored before a rule
    existed stay usable (:meth:`SessionStore.start_session`).
    """
    check_subject_id_syntax(subject_id)
    assert isinstance(subject_id, str)
    why = _personal_data_problem(subject_id)
    if why is not None:
        raise _subject_id_error(why)
    return subject_id
