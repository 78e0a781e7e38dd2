"""The controller kinds a scenario may name (controller.kind), each the
dataclass of its section: a ControllerParams (scenario/control.py)
registered under its kind with `register_controller`. The built-in kinds
are imported when first named; another package's are found through the
entry points of ENTRY_POINTS (name: the kind, value: the module that
registers it). It sits below the scenario's sections, which check a kind
against it, and below the controllers, which register here, so that no
import runs up."""

import functools
import importlib
from importlib.metadata import entry_points

# The built-in kinds: kind -> the module that registers it.
BUILT_IN = {
    "subspace_lqr": "quadbat_drake.control.subspace_lqr",
    "geometric": "quadbat_drake.control.geometric",
}
# The entry-point group of other packages' controllers.
ENTRY_POINTS = "quadbat_drake.controllers"

_REGISTERED: dict[str, type] = {}  # kind -> its section's dataclass


def register_controller(kind: str):
    """A class decorator: makes the dataclass it decorates (a
    ControllerParams) the section of controller.kind `kind`, whose
    add_ground and add_on_board build the strategy."""
    def register(cls: type) -> type:
        _REGISTERED[kind] = cls
        return cls
    return register


@functools.cache
def _plugins() -> dict[str, object]:
    """kind -> entry point, of the installed packages' controllers."""
    return {point.name: point for point in entry_points(group=ENTRY_POINTS)}


def controller_kinds() -> tuple[str, ...]:
    """The controller.kind values known: the built-in ones, those
    registered, those of other packages."""
    return tuple(dict.fromkeys([*BUILT_IN, *_REGISTERED, *_plugins()]))


def controller_type(kind: str) -> type:
    """The section dataclass of controller.kind `kind`, its module
    imported if need be (KeyError if no kind of that name is known)."""
    if kind not in _REGISTERED:
        if kind in BUILT_IN:
            importlib.import_module(BUILT_IN[kind])
        elif kind in _plugins():
            _plugins()[kind].load()
    return _REGISTERED[kind]


def kind_of(cls: type) -> str:
    """The kind `cls` is registered as ("" if it is not)."""
    return next((kind for kind, registered in _REGISTERED.items()
                 if registered is cls), "")
