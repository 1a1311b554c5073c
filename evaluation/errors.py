"""Errors of the evaluation layer that the command line reports as a user's mistake."""


class InputError(ValueError):
    """An input the evaluation cannot take (a file, a flag's value): the message names
    what is wrong and the fix. `chameleon` prints it as one line and exits 2, having
    written nothing."""
