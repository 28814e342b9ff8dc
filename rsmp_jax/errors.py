"""User-facing errors: raised for bad input, printed by the CLI as one line, exit code 2."""


class UserError(Exception):
    """A problem with the user's input (file, config, argument); the message names it."""
