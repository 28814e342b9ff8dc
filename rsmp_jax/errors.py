"""User-facing errors: raised for bad input, printed by the CLI as one line, exit code 2."""


class UserError(Exception):
    """A problem with the user's input (file, config, argument); the message names it."""

    exit_code = 2


class OutOfSpace(UserError):
    """A write that failed for want of space (full disk, quota, file-size limit): exit code 1, since the
    same command run again, once there is room, resumes."""

    exit_code = 1
