"""The model room's errors: a generated folder that cannot be used (:class:`ModelError`),
and one that is older than its spec (:class:`StaleSpecWarning`); both derive from the
package's one root, :mod:`forcectrl.io.errors`."""

from __future__ import annotations

from forcectrl.io.errors import ForcectrlWarning, InputError


class ModelError(InputError, RuntimeError):
    """A generated model folder that cannot be used (missing, corrupt or stale)."""


class StaleSpecWarning(ForcectrlWarning):
    """The spec a model folder was generated from has changed since (the model is old)."""
