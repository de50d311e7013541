"""`moodcross play`: one participant's session of the protocol with a person at the wheel.

Modules: `geometry` (the network's lanes and cars in metres, sumolib only), `window` (the
pygame window, keyboard and gamepad), `music` (the block songs or generated placeholders),
`session` (the study directory and the trial loop, reusing moodcross.session and
moodcross.records), `cli` (the subcommand's flags). pygame is imported lazily, only here.
"""

from __future__ import annotations

import os
from types import ModuleType

from moodcross.errors import MoodcrossError


def require_pygame() -> ModuleType:
    """pygame-ce, or one line naming the extra that installs it."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")  # no banner on stdout
    try:
        import pygame
    except ImportError:
        raise MoodcrossError("moodcross play needs pygame-ce: pip install 'moodcross[play]' "
                             "(or pip install -e \".[play]\" in a checkout)") from None
    return pygame
