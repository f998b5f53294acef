"""``python -m service.cli``: the ``overture`` command, as child processes start it."""

import os
import sys

if not __package__:
    # Run as a file, ``python .../service/cli/__main__.py``: how huey's consumer re-executes
    # itself on SIGHUP when it was started as ``python -m service.cli worker``. Python then puts
    # service/cli/ first on sys.path, from where ``service`` cannot be imported (and a module
    # there could shadow the standard library's, as service/queue.py once did); the project's
    # folder is what belongs there.
    sys.path[0] = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from service.cli import entry  # noqa: E402  (sys.path first)

sys.exit(entry())
