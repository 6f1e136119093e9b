import sys

from puzzlebot.cli import main

sys.exit(main())
