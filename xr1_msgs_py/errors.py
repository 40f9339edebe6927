"""The one exception type of the message layer: it always names the offending field."""


class MessageError(ValueError):
    """A message (or an array meant to become one) is malformed.

    `field` is the message field (or argument) at fault, e.g. ``"step"`` or ``"position"``.
    """

    def __init__(self, msg_type: str, field: str, problem: str) -> None:
        self.msg_type = msg_type
        self.field = field
        self.problem = problem
        super().__init__(f"{msg_type}.{field}: {problem}")
