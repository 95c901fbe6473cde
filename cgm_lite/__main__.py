import sys

from cgm_lite.cli import main

sys.exit(main())
