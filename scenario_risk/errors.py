"""The one error type the command line turns into exit status 2 and a single line on stderr."""


class InputError(ValueError):
    """Bad user input (a file, a column, a count): the message names what is wrong."""
