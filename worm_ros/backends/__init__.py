"""Pump backends of the valve controller: the simulated plant and the pump-driver board."""
from importlib import import_module

from worm_ros.backends.base import BackendReading, PumpBackend, ResetOutcome

_BACKEND_MODULES = {
    'sim': ('worm_ros.backends.sim_backend', 'SimBackend'),
    'serial': ('worm_ros.backends.serial_backend', 'SerialBackend'),
}

BACKEND_NAMES = tuple(_BACKEND_MODULES)


def backend_class(name: str) -> type[PumpBackend]:
    """Return the backend class called ``name``, importing only that backend's module."""
    try:
        module_name, class_name = _BACKEND_MODULES[name]
    except KeyError:
        raise ValueError(
            f'backend: unknown backend {name!r}, expected one of {", ".join(BACKEND_NAMES)}'
        ) from None
    return getattr(import_module(module_name), class_name)


__all__ = ['BACKEND_NAMES', 'BackendReading', 'PumpBackend', 'ResetOutcome', 'backend_class']
