"""
tirecav_core: coupled tire structure / air-cavity model (pure numpy/scipy).

The model follows L. Molisani, *A Coupled Tire Structure-Acoustic Cavity Model*
(Virginia Tech, 2004), with the corrections listed in ``docs/model.md``.
Time convention: harmonic quantities vary as exp(+i omega t).
"""

from tirecav_core.errors import InputError, ParameterError, TirecavError, TirecavWarning

__all__ = ['InputError', 'ParameterError', 'TirecavError', 'TirecavWarning']
