"""The one exception the Maya client shows to a person: what went wrong and what to do about it."""


class UserError(Exception):
    """A problem the artist can fix (a wrong field, an unreachable server, a cancelled run). Its text is
    shown as is in a dialog, so it says what to do."""
