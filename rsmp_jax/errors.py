"""User-facing errors: raised for bad input, printed by the CLI as one line, exit code 2."""


class UserError(Exception):
    """A problem with the user's input (file, config, argument); the message names it."""

    exit_code = 2
    label = "error: "  # what the CLI prints between "rsmp: " and the message


class OutOfSpace(UserError):
    """A write that failed for want of space (full disk, quota, file-size limit): exit code 1, since the
    same command run again, once there is room, resumes."""

    exit_code = 1


SIGNAL_EXIT_CODES = {"SIGINT": 130, "SIGTERM": 143}  # the shell's codes for a run stopped by a signal


class Stopped(UserError):
    """A run stopped by a signal or its time cap before its last step (its checkpoint saved, so the same
    command resumes): exit code the shell's for the signal (130 SIGINT, 143 SIGTERM), 0 for a time cap."""

    label = ""  # not an error: the message says how to resume

    def __init__(self, message: str, reason: str):
        super().__init__(message)
        self.exit_code = SIGNAL_EXIT_CODES.get(reason, 0)
