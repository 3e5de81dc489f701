"""``python -m msviper_gym`` is the ``msviper`` command."""

import sys

from msviper_gym.cli import main

sys.exit(main())
