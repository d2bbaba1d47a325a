"""`python -m dsops` (and `torchrun -m dsops train ...`): the same entry point as the `dsops` script."""
import sys

from dsops.cli import main

sys.exit(main())
