"""``python -m aov_addon bake …`` (see cli.py for the contract)."""
import sys

from .cli import main

sys.exit(main())
