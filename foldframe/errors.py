"""User-facing errors.

Every mistake a user can make (a bad file, a bad spec value, an unstable
setting) raises a subclass of :class:`FoldframeError` whose message is one line
naming the file, field or value and what was expected.  The CLI prints that line
and exits with status 2, no traceback.  Anything else is a bug in foldframe.
"""
from __future__ import annotations


class FoldframeError(Exception):
    """Base class of errors caused by user input; the message is one line."""


class SurfaceError(FoldframeError):
    """A surface is not a closed, consistently oriented 2-manifold, or cannot be read."""


class MeshFileError(SurfaceError):
    """A tetrahedral mesh file (``.mesh``) cannot be read: the message names the file, the line and
    what was expected there.  A :class:`SurfaceError`, so code that catches bad scene geometry
    catches it too."""


class MaskError(FoldframeError):
    """A voxel mask cannot be read, or does not cover the surface."""


class PluginError(FoldframeError):
    """A plugin is unknown, failed to import, or got invalid parameters."""


class SpecError(FoldframeError):
    """An experiment spec is invalid; the message names the file and key."""


class InstabilityError(FoldframeError):
    """A simulation would be, or became, numerically unstable."""


class ConstraintError(FoldframeError):
    """A constraint could not keep its guarantee (e.g. no safe position found)."""


class StoreError(FoldframeError):
    """A result store is written by another process, holds a result the run would replace,
    is damaged, or could not be written (disk full, write error)."""


class StoreBusyError(StoreError):
    """Another process holds the store's lock (it is writing the store now)."""


class StoreWarning(UserWarning):
    """A result store was read up to its last committed snapshot; later data was left out."""


class PluginDeprecationWarning(FutureWarning):
    """An installed plugin uses a name of an older plugin API that still works for one release
    (the message names its distribution and the new name).  A FutureWarning, not a
    DeprecationWarning, because Python shows it by default: the person who sees it is whoever runs
    foldframe with that plugin installed, who must know the plugin will stop working."""


class FusionWarning(UserWarning):
    """A force that declares element terms runs on its own instead of in the fused passes (it
    shares a rest-state variable with a plugin outside them): the same model, at the cost of its
    own loop over the elements."""
