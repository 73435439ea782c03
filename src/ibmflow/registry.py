"""Registries of pluggable physics: built-ins registered in code, plugins from entry points.

The pattern follows xarray's backend registry: built-ins come from a table of ``"module:attr"``
strings (``BUILTINS``, read like entry points, so no built-in module imports the registry and the
registry imports none of them until a kind is asked for), external plugins from
``importlib.metadata.entry_points(group=...)``; a plugin that fails to load, or that reuses a
built-in name, gives a ``RuntimeWarning`` and is skipped instead of crashing the program.

Every registered object is a class with a ``Params`` attribute: a pydantic model whose ``kind``
field is ``Literal[name]``. The configuration builds its discriminated unions from these models at
load time, so plugin parameters are validated and appear in the JSON Schema.
"""

from __future__ import annotations

import importlib
import os
import warnings
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any, Callable

__all__ = ["Registry", "Entry", "REGISTRIES", "get_registry", "refresh_all", "PluginError",
           "plugin_call"]

DISABLE_ENV = "IBMFLOW_DISABLE_PLUGIN_AUTOLOAD"


@dataclass(frozen=True)
class Entry:
    name: str
    obj: Any
    origin: str  # "built-in" or "plugin <dist> (<module:attr>)"
    package: str = ""  # the distribution a plugin comes from ("" for a built-in)

    @property
    def is_plugin(self) -> bool:
        return bool(self.package)


class PluginError(ValueError):
    """A plugin's code raised (or did not compile): ``plugin X from package Y failed in WHAT``."""

    def __init__(self, entry: Entry, what: str, error: BaseException | str):
        self.kind, self.package, self.what = entry.name, entry.package, what
        detail = error if isinstance(error, str) else _describe(error)
        super().__init__(f"plugin {entry.name} from package {entry.package} failed in {what}: "
                         f"{detail}")


def _describe(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    for noise in ("Failed in nopython mode pipeline (step: nopython frontend)",
                  "Failed in nopython mode pipeline (step: native lowering)"):
        text = text.replace(noise, "").strip()
    if len(text) > 400:
        text = text[:400] + " ..."
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class Registry:
    """A named table of implementations of one kind of physics."""

    def __init__(self, name: str, group: str | None = None, table: dict[str, str] | None = None):
        self.name = name
        self.group = group
        self._table = dict(table or {})  # name -> "module:attr", imported on first use
        self._builtin: dict[str, Entry] = {}
        self._cache: dict[str, Entry] | None = None

    def register(self, name: str) -> Callable[[Any], Any]:
        """Class decorator registering an in-code entry under ``name`` (a registry built at run
        time, e.g. in a test; the package's own built-ins are listed in ``BUILTINS``)."""

        def deco(obj: Any) -> Any:
            if name in self._builtin:
                raise ValueError(f"{self.name}: '{name}' is registered twice")
            _check_contract(self.name, name, obj)
            obj.kind = name
            self._builtin[name] = Entry(name, obj, "built-in")
            self._cache = None
            return obj

        return deco

    def refresh(self) -> None:
        self._cache = None

    def _load_table(self) -> None:
        while self._table:
            name, target = self._table.popitem()
            module, _, attr = target.partition(":")
            obj = getattr(importlib.import_module(module), attr)
            _check_contract(self.name, name, obj)
            obj.kind = name
            self._builtin[name] = Entry(name, obj, "built-in")

    def entries(self) -> dict[str, Entry]:
        if self._table:
            self._load_table()
            self._cache = None
        if self._cache is None:
            found = dict(self._builtin)
            if self.group and not os.environ.get(DISABLE_ENV):
                found.update(self._load_plugins(found))
            self._cache = found
        return self._cache

    def _load_plugins(self, existing: dict[str, Entry]) -> dict[str, Entry]:
        loaded: dict[str, Entry] = {}
        for ep in entry_points(group=self.group):
            dist = getattr(ep.dist, "name", "?") if ep.dist is not None else "?"
            if ep.name in existing or ep.name in loaded:
                warnings.warn(
                    f"{self.group}: plugin '{ep.name}' from {dist} ({ep.value}) reuses a registered "
                    "name; ignored",
                    RuntimeWarning,
                    stacklevel=3,
                )
                continue
            try:
                obj = ep.load()
                _check_contract(self.name, ep.name, obj)
            except Exception as exc:  # a broken plugin must not take the program down
                warnings.warn(
                    f"{self.group}: plugin '{ep.name}' from {dist} ({ep.value}) failed to load: "
                    f"{type(exc).__name__}: {exc}",
                    RuntimeWarning,
                    stacklevel=3,
                )
                continue
            obj.kind = ep.name
            loaded[ep.name] = Entry(ep.name, obj, f"plugin {dist} ({ep.value})", dist)
        return loaded

    def names(self) -> list[str]:
        return sorted(self.entries())

    def get(self, name: str) -> Any:
        entries = self.entries()
        if name not in entries:
            raise KeyError(
                f"unknown {self.name} kind '{name}'; registered: {', '.join(self.names()) or 'none'}"
            )
        return entries[name].obj

    def params_models(self) -> list[type]:
        return [self.entries()[n].obj.Params for n in self.names()]

    def __contains__(self, name: str) -> bool:
        return name in self.entries()

    def __len__(self) -> int:
        return len(self.entries())


def _check_contract(registry: str, name: str, obj: Any) -> None:
    params = getattr(obj, "Params", None)
    if params is None or not hasattr(params, "model_fields"):
        raise TypeError(f"{registry} '{name}' must define a pydantic model attribute 'Params'")
    kind = params.model_fields.get("kind")
    if kind is None:
        raise TypeError(f"{registry} '{name}': Params needs a field kind: Literal['{name}']")
    allowed = getattr(kind.annotation, "__args__", ())
    if tuple(allowed) != (name,):
        raise TypeError(
            f"{registry} '{name}': Params.kind must be Literal['{name}'], found {kind.annotation!r}"
        )


# the built-ins of each registry, "module:attr" like an entry point
BUILTINS: dict[str, dict[str, str]] = {
    "forcing": {
        "volume_fraction": "ibmflow.forcing.volume_fraction:VolumeFraction",
        "direct_forcing": "ibmflow.forcing.direct_forcing:DirectForcing",
        "ghost_cell": "ibmflow.forcing.ghost_cell:GhostCell",
    },
    "interactions": {
        "spring_dashpot": "ibmflow.interactions.spring_dashpot:SpringDashpot",
        "van_der_waals": "ibmflow.interactions.van_der_waals:VanDerWaals",
        "dlvo": "ibmflow.interactions.dlvo:DLVO",
        "lubrication": "ibmflow.interactions.lubrication:Lubrication",
    },
    "initial": {
        "rest": "ibmflow.fluid.initial:Rest",
        "taylor_green": "ibmflow.fluid.initial:TaylorGreen",
        "abc": "ibmflow.fluid.initial:ABCFlow",
        "couette": "ibmflow.fluid.initial:LinearShear",
        "duct": "ibmflow.fluid.initial:LaminarDuct",
    },
    "reference": {
        "taylor_green": "ibmflow.diagnostics.references:TaylorGreenReference",
        "abc": "ibmflow.diagnostics.references:ABCReference",
        "square_duct": "ibmflow.diagnostics.references:SquareDuctReference",
        "plane_couette": "ibmflow.diagnostics.references:PlaneCouetteReference",
        "plane_poiseuille": "ibmflow.diagnostics.references:PlanePoiseuilleReference",
        "zick_homsy": "ibmflow.diagnostics.particle_references:ZickHomsyReference",
        "hofmann_rotation": "ibmflow.diagnostics.particle_references:HofmannReference",
        "couette_sphere": "ibmflow.diagnostics.particle_references:CouetteSphereReference",
        "duct_lift": "ibmflow.diagnostics.particle_references:DuctLiftReference",
        "settling_sphere": "ibmflow.diagnostics.particle_references:SettlingSphereReference",
        "shear_rheology": "ibmflow.diagnostics.particle_references:ShearRheologyReference",
    },
}
GROUPS = {"forcing": "ibmflow.forcing", "interactions": "ibmflow.interactions"}

REGISTRIES: dict[str, Registry] = {name: Registry(name, GROUPS.get(name), table)
                                   for name, table in BUILTINS.items()}


def plugin_call(registry: str, kind: str, what: str, fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)``; when ``kind`` is a plugin and ``fn`` raises, a ``PluginError`` naming the
    plugin, its package and ``what`` failed (a built-in's exception passes through)."""
    entry = REGISTRIES[registry].entries().get(kind)
    if entry is None or not entry.is_plugin:
        return fn(*args)
    try:
        return fn(*args)
    except Exception as exc:
        raise PluginError(entry, what, exc) from exc


def get_registry(name: str) -> Registry:
    return REGISTRIES[name]


def refresh_all() -> None:
    for reg in REGISTRIES.values():
        reg.refresh()
