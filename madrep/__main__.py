import sys

from madrep.cli import main

sys.exit(main())
