"""The exception of the log package: a damaged, truncated or unreadable MCAP file."""

from ..errors import FPSError


class LogError(FPSError):
    """An MCAP log that cannot be read (past some point).

    ``path`` is the file, ``offset`` the byte offset of the first damaged record (None when it
    does not apply, e.g. a missing file). The message names both.
    """

    def __init__(self, message, *, path=None, offset=None):
        where = []
        if path is not None:
            where.append(f"file {path}")
        if offset is not None:
            where.append(f"offset {offset}")
        super().__init__(f"{message} ({', '.join(where)})" if where else message)
        self.path = path
        self.offset = offset
