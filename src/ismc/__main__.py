"""`python -m ismc ...`: the same command line as `ismc ...`."""
import sys

from ismc.cli import main

sys.exit(main())
