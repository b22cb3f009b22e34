"""The one exception type a user sees: the CLI prints its message as a single line, no traceback."""


class GazemimicError(Exception):
    """A problem with the user's input or environment, worded for the user.

    The message should name the file, and where it applies the row and the field, so that one line
    is enough to find and fix the problem.
    """


def located(path: object, message: str, *, row: int | None = None, field: str | None = None) -> str:
    """Format `file:row: field: message`, leaving out the parts that do not apply."""
    where = str(path)
    if row is not None:
        where += f":{row}"
    if field is not None:
        return f"{where}: {field}: {message}"
    return f"{where}: {message}"
