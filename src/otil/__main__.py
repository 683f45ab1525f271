"""``python -m otil ...``: the ``otil`` command."""

from otil.cli import main

raise SystemExit(main())
