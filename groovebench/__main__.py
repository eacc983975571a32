import sys

from groovebench.cli import main

sys.exit(main())
