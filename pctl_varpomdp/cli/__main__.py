import sys

from pctl_varpomdp.cli import main

sys.exit(main())
