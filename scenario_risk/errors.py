"""The error types the command line turns into one line on stderr: InputError (exit status 2), PolicyError (1)."""


class InputError(ValueError):
    """Bad user input (a file, a column, a count): the message names what is wrong."""


class PolicyError(RuntimeError):
    """A user's policy failed while it was being run (it raised, or returned unusable actions): the message names
    the policy and the step; the policy's own exception, where there is one, is the __cause__."""
