"""`python -m rattlejax ...`: the same command line as `rattlejax ...`."""

from .cli import main

raise SystemExit(main())
