"""`python -m rattlejax ...`: the same command line as `rattlejax ...`."""

from .cli import console_main

console_main()
