"""``python -m gi_bench.cli``: the `gi-bench` command."""

import sys

from gi_bench.cli import main

sys.exit(main())
