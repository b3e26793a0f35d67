"""The wire seam: the only code of the project that imports pymavlink (DESIGN.md §2, §4).

MAVLink 2 everywhere: ``MAVLINK20=1`` is set here, before pymavlink is first imported.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"
