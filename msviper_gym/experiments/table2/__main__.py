"""``python -m msviper_gym.experiments.table2``: Table II from the command line."""

from msviper_gym.experiments.table2.run import main

raise SystemExit(main())
