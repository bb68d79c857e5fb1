"""The project's error base class.

Every error that the project raises on purpose, about input it was given (a file, a directory, a
flag, a config value), derives from :class:`JunctionError`. The ``junction`` dispatcher
(``train/cli.py``) prints such an error as one line, ``junction CMD: error: MESSAGE``, and exits
with :data:`EXIT_USAGE`. Anything else (a bug, an error deep inside numpy, torch or
stable-baselines3) keeps its traceback and Python's exit code 1.

It lives in ``sumo_net``, the bottom layer that ``env``, ``generate`` and ``train`` all import
and that imports none of them, so no layer needs another to define its errors. Subclasses that
were ``ValueError`` (or ``RuntimeError``, ``FileExistsError``) keep that base too, so existing
``except ValueError`` handlers and ``pytest.raises(ValueError)`` still catch them.
"""

from __future__ import annotations

#: Exit code of a JunctionError (and of argparse's usage errors).
EXIT_USAGE = 2


class JunctionError(Exception):
    """An error about the project's input, with a message that names the problem (and its file)."""


class UsageError(JunctionError, ValueError):
    """A command-line value refused by the command's own checks (argparse cannot see it)."""
