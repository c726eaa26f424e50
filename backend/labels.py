"""The one rule for text that names things: task labels and patient codes.

Both must be printable (``str.isprintable``: no control characters such as NUL,
tab or line breaks, no format characters such as the bidirectional overrides
U+202E or U+2066, which make a label read differently from what it is, no
zero-width characters). A task label must also not begin with a formula
character (``=``, ``+``, ``-``, ``@``): it lands in exported CSVs
(``backend.csvsafe``).

A patient code is kept in Unicode NFC (:func:`normal_code`): ``A`` + U+0301 and
``Á`` are one code. Two codes that merely look alike (Latin ``P-A``, Cyrillic
``Р-А``, Greek ``P-Α``; ``O`` and ``0``) share their UTS #39 confusable skeleton
(:func:`code_skeleton`, ICU's ``SpoofChecker``); ``backend.patients`` refuses a code
whose skeleton a patient the caller sees already has (ADR 0016). ``Patient.code``
normalises and stores the skeleton whenever it is set (``backend.db``).

Used by the API schemas (``backend.schemas``), the upload form, the file parser
(``backend.ingest``) and the CLI: each calls :func:`task_problem` /
:func:`code_problem`, or the raising :func:`check_task` / :func:`check_code`.
"""

from __future__ import annotations

import re
import unicodedata
from functools import cache
from typing import Any

from backend.csvsafe import FORMULA_START

#: The longest patient code in characters, after normalisation (the column's length).
MAX_CODE = 64
#: The longest device serial number (the column's length).
MAX_SERIAL = 40
#: A device serial number as printed on the device: ASCII letters and digits, with spaces,
#: dots, slashes and hyphens between them (the API schema states the same pattern).
SERIAL_PATTERN = r"^[A-Za-z0-9](?:[A-Za-z0-9 ./-]*[A-Za-z0-9])?$"


def _unprintable(value: str) -> str | None:
    for ch in value:
        if not ch.isprintable():
            return char_name(ch)
    return None


def normal_code(code: str) -> str:
    """``code`` stripped and in Unicode NFC: canonically equivalent spellings become one."""
    return unicodedata.normalize("NFC", code.strip())


@cache
def _spoof_checker() -> Any:
    import icu  # PyICU (pyicu-wheels): loaded on the first code, not at start

    return icu.SpoofChecker()


def code_skeleton(code: str) -> str:
    """The UTS #39 confusable skeleton of ``code`` (ICU): equal for codes that look alike.

    The skeleton is a key, never shown: ``P-001`` and ``P-OO1`` both give ``P-OOl``.
    It is case-sensitive, as UTS #39 is (``p-a`` and ``P-A`` do not look alike).
    """
    return str(_spoof_checker().getSkeleton(0, normal_code(code)))


def char_name(ch: str) -> str:
    """``U+0420 CYRILLIC CAPITAL LETTER ER``: a character as a clinician can tell it apart."""
    name = unicodedata.name(ch, "")
    return f"U+{ord(ch):04X}" + (f" {name}" if name else "")


def first_difference(a: str, b: str) -> str | None:
    """Where ``a`` first differs from ``b`` that look alike: ``"character 1 is U+0420 ...,
    not U+0050 ..."``; None when they are the same string."""
    for i, (x, y) in enumerate(zip(a, b, strict=False), 1):
        if x != y:
            return f"character {i} is {char_name(x)}, not {char_name(y)}"
    if len(a) != len(b):
        return f"it has {len(a)} characters, not {len(b)}"
    return None


def code_problem(code: str) -> str | None:
    """Why ``code`` is not a valid patient code, or None."""
    bad = _unprintable(code)
    if bad:
        return f"a patient code must be printable text; this one contains {bad}"
    return None


def task_problem(task: str) -> str | None:
    """Why ``task`` is not a valid task label, or None."""
    bad = _unprintable(task)
    if bad:
        return f"a task label must be printable text; this one contains {bad}"
    if task.startswith(FORMULA_START):
        return (
            f"a task label must not begin with {task[0]!r} "
            f"(one of {' '.join(FORMULA_START)}: spreadsheets read it as a formula)"
        )
    return None


def check_code(code: str) -> str:
    """``code`` stripped and in NFC (:func:`normal_code`), or ValueError saying why it is refused."""
    code = normal_code(code)
    if not code:
        raise ValueError("the patient code must not be blank")
    if len(code) > MAX_CODE:
        raise ValueError(f"a patient code has at most {MAX_CODE} characters; this one {len(code)}")
    why = code_problem(code)
    if why:
        raise ValueError(why)
    return code


def check_serial(serial: str) -> str:
    """``serial`` as it is, or ValueError saying why it is not a device serial number."""
    if not serial.strip():
        raise ValueError("the device serial number must not be blank (send null to clear it)")
    if len(serial) > MAX_SERIAL:
        raise ValueError(
            f"a device serial number has at most {MAX_SERIAL} characters; this one {len(serial)}"
        )
    if not re.fullmatch(SERIAL_PATTERN, serial):
        bad = next((ch for ch in serial if not re.fullmatch(r"[A-Za-z0-9 ./-]", ch)), None)
        raise ValueError(
            "a device serial number is letters A-Z and digits, with spaces, dots, slashes or "
            "hyphens between them"
            + (
                f"; this one contains {char_name(bad)}"
                if bad
                else "; it must begin and end with a letter or digit"
            )
        )
    return serial


def check_task(task: str) -> str:
    """``task`` stripped, or ValueError saying why it is refused."""
    task = task.strip()
    if not task:
        raise ValueError("the task label must not be blank")
    why = task_problem(task)
    if why:
        raise ValueError(why)
    return task
