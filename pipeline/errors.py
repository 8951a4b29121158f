class UserError(Exception):
    """A problem with what the user asked for (bad input, bad option).

    The command line prints its message as one line and exits with status 2.
    """


def check_seed(seed, key: str = "seed") -> int:
    """``seed`` as an int; ``UserError`` naming ``key`` unless it is an integer from 0 to
    2**63 - 1, which every random generator the stages use (numpy's, torch's) takes."""
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < 2 ** 63:
        raise UserError(f"{key} must be an integer from 0 to 2**63 - 1, got {seed!r}")
    return int(seed)


def check_flag(value, key: str) -> bool:
    """``value`` as a bool; ``UserError`` naming ``key`` unless it is true or false (a string
    such as ``maybe`` would otherwise count as true)."""
    if not isinstance(value, bool):
        raise UserError(f"{key} must be true or false, got {value!r}")
    return value
