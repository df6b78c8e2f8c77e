"""Exceptions and warnings of tirecav."""


class TirecavError(ValueError):
    """Base class of every error tirecav raises for bad input."""


class ParameterError(TirecavError):
    """
    A model parameter is unknown, of the wrong type or out of range.

    Attributes
    ----------
    name : str
        Dotted parameter name (as in the parameters file), e.g. ``tire.width``.

    """

    def __init__(self, name: str, message: str) -> None:
        super().__init__(f'{name}: {message}')
        self.name = name


class InputError(TirecavError):
    """Input data (a file, a signal, a bag) is malformed or not usable."""


class TirecavWarning(UserWarning):
    """Warnings of tirecav (loss of contact, truncation, approximations)."""
