"""``python -m npc_sdk.cli``: the ``npc-sdk`` command."""

import sys

from npc_sdk.cli import main

sys.exit(main())
