class UserError(Exception):
    """A problem with what the user asked for (bad input, bad option).

    The command line prints its message as one line and exits with status 2.
    """
