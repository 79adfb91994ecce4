"""The errors a user can cause. The CLI prints their message as one line and exits 2."""


class GranchainError(Exception):
    """Base of every user-facing error: its message is the whole, one-line explanation."""


class Unresolvable(ValueError):
    """An ``auto`` rule that does not apply to the scene; its message is what was expected."""
