import sys

from quadadapt.cli import main

sys.exit(main())
