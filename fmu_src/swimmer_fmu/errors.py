"""The error every slave of this package raises from an FMI call (read by ``native/bridge.c``)."""


class SwimmerFMUError(RuntimeError):
    """A failed FMI call. ``category`` is its log category; ``refused`` says the call was refused and
    changed nothing (the bridge then leaves the instance in its FMI state)."""

    def __init__(self, category: str, message: str, refused: bool = False):
        super().__init__(message)
        self.category, self.refused = category, refused
