"""Error classes shared by every stage.

One base class, :class:`HeadmonError`; the CLI prints its message as one line
(``Error: ...``) and exits 1. Messages say what went wrong, where (file and byte offset
or line) and what to do about it.
"""


class HeadmonError(Exception):
    "Base class of every error headmon reports to a user"


class InputError(HeadmonError):
    "An input file is missing, unreadable, of the wrong kind or corrupt"


class CorruptInput(InputError):
    "Corrupt bytes were found and --strict asked for a failure"

    def __init__(self, path, offset, what, hint="rerun without --strict to skip and count corrupt frames"):
        self.path, self.offset, self.what = path, offset, what
        super().__init__(f"{path}: byte {offset}: {what} ({hint})")


class ConfigError(HeadmonError):
    "An option or configuration value is invalid"


class DegenerateInput(HeadmonError):
    "The data cannot support the requested computation (too short, too few poses, saturated...)"


class HeadmonWarning(UserWarning):
    "A non-fatal problem a user should know about"
