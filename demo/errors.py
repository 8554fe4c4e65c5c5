"""Errors the CLI reports in one line with exit status 2 (bad input, missing artefacts)."""


class UserError(Exception):
    """Something the user can fix; the message says what and how."""


class MissingModelsError(UserError):
    """Trained models are missing; the message names the command that builds them."""
