import sys

from seapath.cli import main

sys.exit(main())
