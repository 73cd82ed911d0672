import sys

from arlo_dag.app.cli import main

sys.exit(main())
