"""The one exception type of :mod:`fps_msgs_py`."""


class MessageError(ValueError):
    """A ROS message or a record array does not fit the fps_msgs_py contract.

    Raised for malformed incoming messages (wrong ``point_step``, data length,
    missing or mistyped field, bad joint name, ...) and for record arrays that
    cannot be turned into a message (missing column, value out of range, ...).
    The message always names the field and the offending value.
    """
