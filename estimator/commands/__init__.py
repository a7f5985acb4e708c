"""`fdn` subcommands that belong to the estimator (train, describe, evaluate), and the help-text helpers of all."""

from __future__ import annotations

import re

__all__ = ["cli_description", "count_noun"]

_ROLE = re.compile(r":[a-z]+:`(~?)([^`]+)`")  # :func:`name`, :class:`~pkg.Name` (shown as Name)
_LITERAL = re.compile(r"``([^`]+)``")


def cli_description(doc: str | None) -> str:
    """A command module's docstring as plain text for argparse's ``description=``.

    Inline literals and roles (RST markup) lose their backquotes, so ``--help`` prints ``--seconds`` and
    ``manifest.json`` as a terminal user types them; the layout (paragraphs, lists, indented synopses) is kept for
    ``argparse.RawDescriptionHelpFormatter``. ``None`` (docstrings stripped by ``python -OO``) gives ``""``.
    """
    if not doc:
        return ""
    text = _ROLE.sub(lambda m: m.group(2).rsplit(".", 1)[-1] if m.group(1) else m.group(2), doc)
    return _LITERAL.sub(r"\1", text).strip()


def count_noun(n: int, noun: str) -> str:
    """``"1 episode"``, ``"3 episodes"``: ``n`` and ``noun`` with a plural ``s`` unless ``n == 1``."""
    return f"{n} {noun}{'' if n == 1 else 's'}"
