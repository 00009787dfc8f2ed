"""``python -m jaxsoft`` is the ``jaxsoft`` command."""

from .cli import main

raise SystemExit(main())
