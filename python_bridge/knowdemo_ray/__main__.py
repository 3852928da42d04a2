"""`python -m knowdemo_ray` (the `knowdemo-ray` command)."""

import sys

from .cli import main

sys.exit(main())
