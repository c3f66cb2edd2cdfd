"""``python -m groundstation.cli``: the ``groundstation`` command."""

from groundstation.cli.parser import main

raise SystemExit(main())
