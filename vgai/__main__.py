"""``python -m vgai``: the same as the ``vgai`` console script (child processes start this way)."""

from vgai.cli import main

raise SystemExit(main())
