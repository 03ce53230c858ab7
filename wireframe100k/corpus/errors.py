"""``CorpusError``: a fetch, survey or selection problem the user can act on (``[stage] path: message``)."""

from __future__ import annotations

from ..errors import WireframeError


class CorpusError(WireframeError):
    """Stage ``fetch``, ``survey``, ``select`` or ``dedupe`` (given where raised)."""

    stage = "abc"
