"""Scenes: pydantic models of the config files, built from the plugin registry.

A scene is one YAML file naming one plugin of each family (``kernel``, ``rule``, ``driver``) plus a
list of ``observables``, and the core sections ``lattice``, ``numerics``, ``output`` and ``seed``.
For each family the model is a discriminated union on ``name`` of the plugins' own ``Config`` models,
so that an error names the plugin: ``kernel.eshelby.kappa: Input should be greater than 0``.
"""
from __future__ import annotations

import difflib
import json
import math
import re
import types
import typing
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, Optional, Union

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    NonNegativeFloat,
    NonNegativeInt,
    PositiveFloat,
    PositiveInt,
    PrivateAttr,
    ValidationError,
    create_model,
    field_validator,
    model_validator,
)

from .errors import SceneError

INT64_MAX = 2**63 - 1
MAX_SITES = 2**31 - 1  # the largest lattice a run accepts (memory: about 40 bytes of state per site)
DT_MIN = 1e-4  # the smallest forward-Euler step a run accepts (units of τ)


class CoreConfig(BaseModel):
    """Base of the core's scene sections: unknown keys are errors, values are frozen."""
    model_config = ConfigDict(extra="forbid", frozen=True)


class LatticeConfig(CoreConfig):
    """The sites. ``shape`` is ``[Lx, Ly]`` or ``[Lx, Ly, Lz]`` for lattice models (any aspect
    ratio) and ``[N]`` for walker and mean-field systems (no lattice array, no FFT)."""

    shape: Annotated[list[PositiveInt], Field(min_length=1, max_length=3, description="[Lx, Ly], [Lx, Ly, Lz] or [N]")]
    initial_stress: Literal["zero", "compatible", "iid"] = Field(
        "compatible",
        description="zero; compatible = G∗η (η white noise without q=0 part), no component on the "
        "kernel's zero modes; iid = i.i.d. Gaussian (puts quenched disorder on the zero modes: "
        "the steady state then depends on the seed)",
    )
    initial_std: Annotated[float, Field(ge=0.0, le=1e3)] = Field(
        0.1, description="standard deviation of the initial stress, at most 1000 (thresholds are of order 1: far "
        "larger stresses lose them in rounding and avalanches need not end)")

    pinned: Union[NonNegativeInt, list[NonNegativeInt]] = Field(
        0, description="sites kept from yielding (threshold +∞: their stress follows the kicks of the others "
        "only, the test sites of a mechanical-noise probe): a count spread over the lattice, or a list of "
        "distinct flat site indices; 0: none. Lattice rules only; at least one site must stay free")

    @property
    def n_sites(self) -> int:
        """Number of sites (the product of ``shape``)."""
        n = 1
        for s in self.shape:
            n *= s
        return n

    @field_validator("shape")
    @classmethod
    def _size(cls, shape: list[int]) -> list[int]:
        n = math.prod(shape)
        if n > MAX_SITES:
            raise ValueError(f"{shape} has {n} sites, more than a run can hold ({MAX_SITES})")
        return shape

    @model_validator(mode="after")
    def _pinned_fit(self) -> "LatticeConfig":
        p, n = self.pinned, self.n_sites
        if isinstance(p, list):
            if not p:
                raise ValueError("pinned: an empty list; write 0 for no pinned sites")
            if len(set(p)) != len(p):
                raise ValueError("pinned: the site indices must be distinct")
            if max(p) >= n:
                raise ValueError(f"pinned: site {max(p)} is outside the lattice of {n} sites (flat indices 0…{n - 1})")
            count = len(p)
        else:
            count = p
        if count >= n and count:
            raise ValueError(f"pinned: {count} pinned sites on a lattice of {n}: at least one site must be free to yield")
        return self


class NumericsConfig(CoreConfig):
    """Time integration, precision and FFT settings of a run."""
    dt: PositiveFloat = Field(
        0.01,
        description="forward-Euler time step (units of τ) of scheme euler (the exact scheme has none), at least "
        "1e-4 (an avalanche lasts a few τ: smaller steps make it millions of steps long); 0.01 is the "
        "cheapest dt whose bias of <x_min>, flow stress and P(x→0) is within 1% of the dt → 0 limit "
        "(docs/performance.md); the upper bound is the kernel's forward-Euler stability, checked when "
        "the run is built",
    )
    scheme: Literal["auto", "euler", "exact", "local"] = Field(
        "auto",
        description="integration of the avalanche (or of a time-driven driver's segments): euler = forward "
        "Euler with time step dt; exact = continuous time, event by event (no time step: dt is ignored; "
        "rules that offer it: see docs/architecture.md, The exact scheme; under strain_rate and stress "
        "too, docs/rheology.md); local = the exact scheme's dynamics with its candidate list from a tree of "
        "boxes instead of a sweep of the lattice per event (quasistatic drivers only; docs/architecture.md, "
        "The local scheme; its measured speed: docs/performance.md); "
        "auto = exact where the rule's law and the driver allow "
        "it (the quasistatic Picard family: faster and without dt bias, docs/performance.md), euler "
        "otherwise (time-driven drivers unless exact is named, laws exact does not integrate); the scheme "
        "used is stored in /numerics",
    )
    dtype: Literal["float64", "float32"] = "float64"
    fft_threshold: Union[NonNegativeInt, Literal["auto", "measured"]] = Field(
        "auto",
        description="propagate by FFT when more than this many sites are active, by real-space "
        "kernel columns otherwise (both exact); auto: the engine's calibrated cost model "
        "(deterministic); measured: time both on this machine when the run starts (the value used "
        "is stored in /numerics; runs are then reproducible only with that value set explicitly)",
    )
    fft_backend: Literal["auto", "pyfftw", "scipy"] = Field(
        "auto",
        description="the library of the FFT steps; auto: scipy.fft up to 4096 sites (pyfftw's import costs "
        "about half a second, and FFT steps are rare at these sizes), pyfftw above when it is installed; a "
        "resumed run keeps the backend it was started with",
    )
    recompute_every: NonNegativeInt = Field(
        1000,
        description="every this many avalanches, recompute the stress exactly from the plastic "
        "strain (Σ = Σ(0) + γ + G∗ε, float64 FFT) and record the drift it corrects; 0: only "
        "measure the drift at the end of the run",
    )
    max_steps: PositiveInt = Field(
        10_000_000, description="an avalanche that takes more integration steps than this stops the run"
    )
    max_work: PositiveFloat = Field(
        1e10,
        description="exact scheme: an avalanche (or a time-driven segment) that does more work than this, in "
        "kernel evaluations (a few ns each: 1e10 is a minute or so), stops the run; it bounds the cost, "
        "which numerics.max_steps (events) does not: an event costs more the more sites are active "
        "(docs/architecture.md, The exact scheme)",
    )

    far_patch: NonNegativeInt = Field(
        0,
        description="local scheme: add a yielded site's strain to the stress only on the patch of offsets "
        "|r_a| <= far_patch around it and keep the rest of its kernel column pending across avalanches, bounded "
        "box by box and added to every stress the scheme compares with a threshold, until one FFT adds all of it "
        "(docs/architecture.md, Deferring the far field); the same dynamics in law. 0: off (every column in "
        "full, the local scheme as it was). Experimental: measured no faster than 0 so far (0.4-1.0 of its speed at "
        "L = 512 and 1024, docs/performance.md); observables that read every stress (distance_histogram) settle it "
        "when they sample",
    )
    far_sources: PositiveInt = Field(
        1024,
        description="local scheme with far_patch: the pending far field is added by one FFT once it holds this "
        "many sources (a cost trade-off only)",
    )

    @model_validator(mode="after")
    def _far_patch_scheme(self) -> NumericsConfig:
        if self.far_patch and self.scheme != "local":
            raise ValueError(f"far_patch: {self.far_patch} is an option of numerics.scheme local, not "
                             f"{self.scheme!r} (set scheme: local, or far_patch: 0)")
        return self

    @field_validator("dt")
    @classmethod
    def _dt_floor(cls, dt: float) -> float:
        if 0.0 < dt < DT_MIN:
            raise ValueError(f"{dt!r} is below {DT_MIN}: an avalanche lasts a few τ, so it would take millions of steps")
        return dt


class OutputConfig(CoreConfig):
    """Where and how often a run writes its file (checkpoints, flushes, progress lines)."""
    path: str = Field("runs/run.h5", description="HDF5 file written by the run")
    flush_every: PositiveInt = Field(1000, description="events buffered in memory before writing")
    progress_every_s: PositiveFloat = Field(10.0, description="seconds between progress lines in logs")
    checkpoint_every_s: NonNegativeFloat = Field(
        600.0, description="wall-clock seconds between checkpoints (the run file is rewritten atomically "
        "with the full state; `ep run --resume`); 0: no timed checkpoints. CLI: --checkpoint-every"
    )
    checkpoint_every_avalanches: NonNegativeInt = Field(
        0, description="avalanches (all, transient included) between checkpoints; 0: none by count"
    )


FAMILY_KEYS = {"kernel": "kernel", "rule": "rule", "driver": "driver", "observable": "observables"}


def _family_type(family: str, configs: dict[str, type]) -> Any:
    models = list(configs.values())
    if not models:
        raise SceneError(f"no {family} plugin is registered")
    if len(models) == 1:
        # pydantic collapses a one-member union; validate the single model and check the name ourselves
        return models[0]
    return Annotated[Union[tuple(models)], Field(discriminator="name")]


LABEL_PATTERN = r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$"


def _labelled(config: type[BaseModel]) -> type[BaseModel]:
    """An observable's config model with the scene's ``label`` key added (the core's, not the plugin's)."""
    return create_model(
        config.__name__, __base__=config, __module__=config.__module__,
        label=(Optional[Annotated[str, Field(pattern=LABEL_PATTERN, max_length=100)]], Field(
            None, description="name of the observable's HDF5 group /observables/<label> (default: the plugin's "
            "name); two entries of one plugin need distinct labels")),
    )


def observable_label(entry: Any) -> str:
    """The group label of a scene's observable entry (a validated config or a stored dict): its
    ``label``, else its plugin's name."""
    label = entry.get("label") if isinstance(entry, dict) else getattr(entry, "label", None)
    name = entry.get("name") if isinstance(entry, dict) else entry.name
    return str(label if label is not None else name)


def observable_json(config: BaseModel) -> str:
    """An observable entry as stored (in the scene and its group's ``config`` attribute): compact JSON,
    without ``label`` when it is the default (so scenes without labels store what they always did)."""
    return json.dumps(_observable_dict(config), separators=(",", ":"), allow_nan=True, ensure_ascii=False)


def _observable_dict(config: BaseModel) -> dict[str, Any]:
    return _drop_default_label(config.model_dump(mode="python"))


def _drop_default_label(d: dict[str, Any]) -> dict[str, Any]:
    if d.get("label", "") is None:
        del d["label"]
    return d


def check_labels(observables: list[Any]) -> None:
    """Raise ``ValueError`` (one line) when two observable entries would write the same group."""
    seen: dict[str, int] = {}
    for i, o in enumerate(observables):
        label = observable_label(o)
        if label in seen:
            j = seen[label]
            what = (f"a second {o.name} needs a distinct label" if o.name == observables[j].name
                    else f"label {label!r} is taken")
            raise ValueError(f"observables[{i}].label: {what} (observables[{j}] writes /observables/{label}); "
                             f"give each one `label: NAME`")
        seen[label] = i


def build_scene_model(registry: Any) -> type[BaseModel]:
    """The ``Scene`` model for the plugins in ``registry``."""
    classes = {f: registry.plugins(f) for f in FAMILY_KEYS}
    fam = {f: {n: cls.Config for n, cls in c.items()} for f, c in classes.items()}
    fam["observable"] = {n: _labelled(c) for n, c in fam["observable"].items()}
    kernel_t = _family_type("kernel", fam["kernel"])
    rule_t = _family_type("rule", fam["rule"])
    driver_t = _family_type("driver", fam["driver"])
    obs_t = _family_type("observable", fam["observable"])

    class SceneBase(CoreConfig):
        #: set by :func:`check_round_trip` once this scene is known to read back from its stored JSON
        _round_trip_checked: bool = PrivateAttr(default=False)
        __single_plugin__: ClassVar[dict[str, str]] = {}  # set on the model below

        @model_validator(mode="before")
        @classmethod
        def _names(cls, data: Any) -> Any:
            if not isinstance(data, dict):
                return data
            for f, key in FAMILY_KEYS.items():
                items = data.get(key)
                if items is None:
                    continue
                if key == "observables" and not isinstance(items, list):
                    continue  # pydantic says "Input should be a valid list"
                for i, item in enumerate(items if key == "observables" else [items]):
                    if not isinstance(item, dict):
                        continue
                    where = f"{key}[{i}]" if key == "observables" else key
                    if "name" not in item:
                        raise ValueError(f"{where}.name: missing; available {f} plugins: {', '.join(sorted(fam[f]))}")
                    if not isinstance(item["name"], str):
                        raise ValueError(f"{where}.name: should be a plugin name (a string), got "
                                         f"{type(item['name']).__name__}; available: {', '.join(sorted(fam[f]))}")
                    if item["name"] not in fam[f]:
                        near = difflib.get_close_matches(item["name"], sorted(fam[f]), n=1, cutoff=0.6)
                        mean = f" (did you mean {near[0]!r}?)" if near else ""
                        raise ValueError(f"{where}.name: unknown {f} plugin {item['name']!r}{mean}; "
                                         f"available: {', '.join(sorted(fam[f]))}")
            return data

        @model_validator(mode="after")
        def _runnable(self: Any) -> Any:  # Any: the fields are added by create_model below
            check_values(self)
            check_labels(self.observables)
            check_plugins_fit(self, classes)
            try:  # the scheme: the rule decides (lattice rules: engine/resolve.py, one table)
                classes["rule"][self.rule.name].check_scheme(self, classes["driver"][self.driver.name])
            except SceneError as e:
                raise ValueError(str(e)) from None
            from .state import check_fit  # declared state: every array a part needs, another provides

            parts = [(f"{f}.{c.name}", classes[f][c.name]) for f, c in
                     (("kernel", self.kernel), ("rule", self.rule), ("driver", self.driver))]
            parts += [(f"observable.{c.name}", classes["observable"][c.name]) for c in self.observables]
            check_fit(parts)
            return self

        def to_json(self) -> str:
            """The scene as stored in run files: compact JSON; a non-finite value that a field allows
            (``Field(allow_inf_nan=True)``) is written as ``NaN``/``Infinity``, so it reads back."""
            d = self.model_dump(mode="python")
            for o in d.get("observables", []):
                _drop_default_label(o)
            return json.dumps(d, separators=(",", ":"), allow_nan=True, ensure_ascii=False)

        def dotted(self, key: str) -> Any:
            obj: Any = self
            for part in key.split("."):
                obj = obj[int(part)] if isinstance(obj, list) else getattr(obj, part)
            return obj

    model = create_model(
        "Scene",
        __base__=SceneBase,
        lattice=(LatticeConfig, ...),
        kernel=(kernel_t, ...),
        rule=(rule_t, ...),
        driver=(driver_t, ...),
        observables=(list[obs_t], Field(default_factory=list)),  # type: ignore[valid-type]  # built at run time
        numerics=(NumericsConfig, Field(default_factory=NumericsConfig)),
        output=(OutputConfig, Field(default_factory=OutputConfig)),
        seed=(NonNegativeInt, 0),
        description=(str, ""),
    )
    model.__single_plugin__ = {FAMILY_KEYS[f]: next(iter(c)) for f, c in fam.items() if len(c) == 1}
    return model


# --------------------------------------------------------------------------- strict values


def _value_problem(v: Any, nonfinite_ok: bool = False) -> str | None:
    """Why a validated leaf value cannot be run (None: it can): non-finite (unless the field says
    ``Field(allow_inf_nan=True)``) or negative-zero floats, integers beyond 64 bits, text that is not
    clean UTF-8."""
    if isinstance(v, bool):
        return None
    if isinstance(v, float):
        if not math.isfinite(v):
            if nonfinite_ok:
                return None
            return f"must be a finite number, got {v!r}"
        if v == 0.0 and math.copysign(1.0, v) < 0:
            return "negative zero (-0.0) is ambiguous; write 0"
    elif isinstance(v, int):
        if abs(v) > INT64_MAX:
            return f"{v} is beyond the engine's 64-bit integers (|n| ≤ {INT64_MAX})"
    elif isinstance(v, str):
        if "\x00" in v:
            return "contains a NUL character"
        try:
            v.encode("utf-8")
        except UnicodeEncodeError:
            return "is not valid UTF-8 text (a lone surrogate)"
    return None


def _allows_nonfinite(info: Any) -> bool:
    return any(getattr(m, "allow_inf_nan", None) is True for m in info.metadata)


def _walk_values(obj: Any, where: str, nonfinite_ok: bool = False):
    """Every leaf of a validated scene with its location as messages write it (``kernel.eshelby.kappa``)
    and whether its field allows non-finite values."""
    if isinstance(obj, BaseModel):
        for k, info in type(obj).model_fields.items():
            yield from _walk_values(getattr(obj, k), f"{where}.{k}" if where else k, _allows_nonfinite(info))
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            yield from _walk_values(v, f"{where}[{i}]", nonfinite_ok)
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield from _walk_values(v, f"{where}.{_loc_part(k)}", nonfinite_ok)
    else:
        yield where, obj, nonfinite_ok


def _located(section: str, value: Any) -> str:
    """The location prefix of a section: plugin sections carry their plugin's name (``kernel.eshelby``)."""
    name = getattr(value, "name", None)
    return f"{section}.{name}" if section in ("kernel", "rule", "driver") and isinstance(name, str) else section


def check_values(scene: BaseModel) -> None:
    """Raise ``ValueError`` naming the first leaf of ``scene`` that validates but cannot be run."""
    for section in type(scene).model_fields:
        value = getattr(scene, section)
        if section == "observables":
            items = [(f"observables[{i}].{o.name}", o) for i, o in enumerate(value)]
        else:
            items = [(_located(section, value), value)]
        for where, v in items:
            for loc, leaf, ok in _walk_values(v, where):
                problem = _value_problem(leaf, ok)
                if problem:
                    raise ValueError(f"{loc}: {problem}")


def check_plugins_fit(scene: Any, fam: dict[str, dict[str, type]]) -> None:
    """Cross-plugin checks from what plugins declare: every counter the driver's config needs
    (``Driver.required_counters``) must be one the rule keeps (``ActivationRule.counters``)."""
    rule_cls = fam["rule"][scene.rule.name]
    driver_cls = fam["driver"][scene.driver.name]
    if scene.lattice.pinned and not getattr(rule_cls, "pins_sites", False):
        able = sorted(n for n, c in fam["rule"].items() if getattr(c, "pins_sites", False))
        raise ValueError(f"lattice.pinned: rule {scene.rule.name!r} cannot keep sites from yielding; "
                         f"rules that can: {', '.join(able) or 'none installed'}")
    needs = getattr(driver_cls, "required_counters", None)
    needs = needs(scene.driver) if needs is not None else {}
    have = set(getattr(rule_cls, "counters", ()))
    for counter, field in needs.items():
        if counter not in have:
            able = sorted(n for n, c in fam["rule"].items() if counter in getattr(c, "counters", ()))
            raise ValueError(
                f"driver.{scene.driver.name}.{field}: needs the rule to count {counter!r}, and rule "
                f"{scene.rule.name!r} counts no {counter} (the steady state would never be reached); "
                f"rules that do: {', '.join(able) or 'none installed'}"
            )


class StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader without its silent surprises: a key given twice in one mapping, a YAML 1.1
    sexagesimal number (``1:30`` is 90 there) and a leading-zero octal integer (``010`` is 8) are errors."""

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        """Build a mapping as the safe loader does, refusing a key given twice in it (merge keys ``<<`` excepted)."""
        if isinstance(node, yaml.MappingNode):
            seen: set = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    dup = key in seen
                except TypeError:
                    continue  # an unhashable key: the base constructor reports it
                if dup:
                    raise yaml.constructor.ConstructorError(
                        "while constructing a mapping", node.start_mark, f"duplicate key {key!r}", key_node.start_mark)
                seen.add(key)
        return super().construct_mapping(node, deep=deep)

    def _plain_number(self, node: Any, kind: str) -> None:
        v = str(self.construct_scalar(node))
        if ":" in v:
            raise yaml.constructor.ConstructorError(
                None, None, f"{v!r} is a YAML 1.1 base-60 number; write it in decimal or quote it", node.start_mark)
        digits = v.lstrip("+-").replace("_", "")
        if kind == "int" and len(digits) > 1 and digits[0] == "0" and digits[1] not in "xXbBoO":
            raise yaml.constructor.ConstructorError(
                None, None, f"{v!r} is a YAML 1.1 octal number; write it without the leading zero or quote it",
                node.start_mark)

    def construct_yaml_int(self, node: Any) -> int:
        """Build a YAML integer, refusing a base-60 (``1:30``) or leading-zero octal (``010``) spelling."""
        self._plain_number(node, "int")
        return super().construct_yaml_int(node)

    def construct_yaml_float(self, node: Any) -> float:
        """Build a YAML float, refusing a base-60 spelling (``1:30.5``)."""
        self._plain_number(node, "float")
        return super().construct_yaml_float(node)


StrictLoader.add_constructor("tag:yaml.org,2002:int", StrictLoader.construct_yaml_int)
StrictLoader.add_constructor("tag:yaml.org,2002:float", StrictLoader.construct_yaml_float)
# YAML 1.1 reads ``1e-6`` (an exponent without a dot) as a string; a person writing a small number means
# a number, as YAML 1.2 does: such scalars resolve to floats (``1.0e-6``, ``1.5``, ``.inf`` already did)
StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def load_yaml(text: str) -> Any:
    """Parse YAML text with :class:`StrictLoader`."""
    return yaml.load(text, Loader=StrictLoader)  # noqa: S506 - a SafeLoader subclass


# --------------------------------------------------------------------------- loading
def _unwrap(t: Any) -> Any:
    """The type inside ``Annotated[...]`` / ``Optional[...]``."""
    while typing.get_origin(t) is typing.Annotated:
        t = typing.get_args(t)[0]
    args = [a for a in typing.get_args(t) if a is not type(None)]
    if typing.get_origin(t) in (typing.Union, types.UnionType) and len(args) == 1:
        return _unwrap(args[0])
    return t


def _models_of(t: Any) -> list[type[BaseModel]]:
    t = _unwrap(t)
    if isinstance(t, type) and issubclass(t, BaseModel):
        return [t]
    if typing.get_origin(t) in (typing.Union, types.UnionType):
        return [m for a in typing.get_args(t) for m in _models_of(a)]
    return []


def _fields_at(model: Any, loc: tuple) -> list[str]:
    """The field names of the model at a validation error's location (``()``: the scene itself), found
    by walking the scene model: list indices, plugin tags of a family union, field names."""
    t: Any = model
    for part in loc:
        t = _unwrap(t)
        if isinstance(part, int):
            args = typing.get_args(t)
            if not args:
                return []
            t = args[0]
            continue
        models = _models_of(t)
        if len(models) > 1:  # a family: the part is the plugin's tag
            tagged = [m for m in models if "name" in m.model_fields and m.model_fields["name"].default == part]
            if not tagged:
                return []
            t = tagged[0]
            continue
        if len(models) == 1 and part in models[0].model_fields:
            t = models[0].model_fields[part].annotation
            continue
        return []
    models = _models_of(t)
    return list(models[0].model_fields) if len(models) == 1 else []


def _hint(e: Any, model: Any) -> str:
    """What to write instead: "did you mean" for an unknown key, the expected form for a mistyped value."""
    kind, loc, inp = e.get("type"), tuple(e["loc"]), e.get("input")
    if kind == "extra_forbidden" and model is not None and loc and isinstance(loc[-1], str):
        near = difflib.get_close_matches(loc[-1], _fields_at(model, loc[:-1]), n=1, cutoff=0.6)
        return f" (did you mean {near[0]!r}?)" if near else ""
    if kind in ("literal_error", "enum") and isinstance(inp, str):  # a misspelt choice: numerics.scheme: exat
        expected = re.findall(r"'([^']*)'", str(e.get("msg", "")))
        near = difflib.get_close_matches(inp, expected, n=1, cutoff=0.6)
        return f" (got {inp!r}; did you mean {near[0]!r}?)" if near else f" (got {inp!r})"
    if kind in ("int_type", "int_parsing", "int_from_float") and not isinstance(inp, (dict, list)):
        return f" (got {inp!r}; a whole number)"
    if kind in ("float_type", "float_parsing") and not isinstance(inp, (dict, list)):
        return f" (got {inp!r}; a number, e.g. 0.05 or 1e-3)"
    if kind in ("bool_type", "bool_parsing") and not isinstance(inp, (dict, list)):
        return f" (got {inp!r}; true or false)"
    if kind == "list_type" and isinstance(inp, (int, float, str)) and not isinstance(inp, bool):
        if loc and loc[-1] == "shape":
            return f" (a list of sizes, e.g. [{inp}, {inp}]; on the command line: --set lattice.shape=[{inp},{inp}])"
        return f" (a list, e.g. [{inp}])"
    return ""


def format_validation_error(err: ValidationError, single: dict[str, str] | None = None, model: Any = None) -> str:
    """One ``dotted.location: message`` per problem, joined by ``; `` (one line).

    ``single`` maps a family key with one registered plugin to its name: pydantic gives no tag in
    the location of a one-member union, so it is put back (``kernel.eshelby.kappa``). ``model``: the
    scene model, for the "did you mean" of an unknown key.
    """
    single = single or {}
    lines = []
    for e in err.errors():
        loc = [_loc_part(p) for p in e["loc"]]
        if loc and loc[0] in single and len(loc) > 1:
            at = 2 if loc[0] == "observables" else 1
            if len(loc) > at and loc[at] != single[loc[0]]:
                loc.insert(at, single[loc[0]])
        if len(loc) > 1 and loc[0] == "observables" and loc[1].isdigit():
            loc = [f"observables[{loc[1]}]"] + loc[2:]
        msg = e["msg"]
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        msg = " ".join(str(msg).split())  # one line, whatever a validator put in its message
        inp = e.get("input")
        if isinstance(inp, float) and math.isnan(inp) and "nan" not in msg.lower():
            msg = f"got NaN, which is not a number ({msg})"  # NaN fails every bound; say so, not 'should be ≥ 0'
        msg += _hint(e, model)
        if loc:
            lines.append(f"{'.'.join(loc)}: {msg}")
        else:  # a model-level validator: our own messages start with their location (rule.name: ...)
            lines.append(msg if re.match(r"^[\w\[\].']+: ", msg) else f"scene: {msg}")
    return "; ".join(lines)


def _loc_part(p: Any) -> str:
    """A location part as written in messages: names as they are, odd keys (``''``, ``'a b'``,
    ``'x\\ny'``, non-strings) quoted with repr so the message stays one unambiguous line."""
    if isinstance(p, int):
        return str(p)
    s = str(p)
    return s if s.isidentifier() and s.isascii() else repr(p)


def set_dotted(data: dict, key: str, value: Any) -> None:
    """Set ``a.b.0.c`` in nested dicts/lists (creating dicts as needed)."""
    parts = key.split(".")
    if any(not p for p in parts):
        raise SceneError(f"--set {key!r}: empty part in the dotted key")
    obj: Any = data
    part: str | int  # an index where obj is a list
    for i, part in enumerate(parts):
        here = ".".join(parts[:i]) or "the scene"
        if isinstance(obj, list):
            if not part.isdigit() or int(part) >= len(obj):
                raise SceneError(f"--set {key}: {here} is a list of {len(obj)} item(s); {part!r} is not one of "
                                 f"its indices 0..{len(obj) - 1}")
            part = int(part)
        elif not isinstance(obj, dict):
            raise SceneError(f"--set {key}: {here} is not a section ({type(obj).__name__}), cannot set {key}")
        if i == len(parts) - 1:
            obj[part] = value
            return
        if isinstance(obj, dict) and (part not in obj or obj[part] is None):
            obj[part] = {}
        obj = obj[part]


def _yaml_problem(e: BaseException) -> str:
    if isinstance(e, yaml.YAMLError):
        mark = getattr(e, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(e, "problem", None) or str(e)
        return f"{where}: {' '.join(str(problem).split())}"
    if isinstance(e, RecursionError):
        return ": nested too deeply"
    return f": bad value: {' '.join(str(e).split())}"  # e.g. !!int 0x, a date 2001-13-45


def parse_override(text: str) -> tuple[str, Any]:
    """``dotted.key=VALUE``; VALUE is read as YAML (``[32,32]``, ``0.05``, ``true``, ``abc``)."""
    if "=" not in text:
        raise SceneError(f"--set {text!r}: expected dotted.key=VALUE")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise SceneError(f"--set {text!r}: expected dotted.key=VALUE")
    try:
        value = load_yaml(raw)
    except Exception as e:
        raise SceneError(f"--set {key}: cannot read value {raw!r}{_yaml_problem(e)}") from None
    return key, value


def read_scene_dict(path: str | Path) -> dict:
    """Read a YAML scene file as a dict; one-line errors for unreadable or malformed files."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise SceneError(f"{path}: cannot read scene: {e.strerror or e}") from None
    try:
        data = load_yaml(text)
    except Exception as e:  # PyYAML's constructors also raise ValueError, IndexError, RecursionError...
        raise SceneError(f"{path}: malformed YAML{_yaml_problem(e)}") from None
    if not isinstance(data, dict):
        raise SceneError(f"{path}: a scene must be a mapping of sections, got {type(data).__name__}")
    return data


def scene_model(registry: Any = None) -> Any:
    """The pydantic model of scenes for the plugins of ``registry`` (default: the process-wide one),
    built once per set of plugins."""
    from .registry import get_registry

    return (registry or get_registry()).derived("scene_model", build_scene_model)


def validate_scene(data: dict, registry: Any = None) -> Any:
    """Validate a scene dict against the installed plugins; one-line errors naming the field."""
    from .registry import get_registry

    model = scene_model(registry or get_registry())
    if not isinstance(data, dict):
        raise SceneError(f"scene: should be a mapping of sections, got {type(data).__name__}")
    try:
        return model.model_validate(data, strict=True)
    except ValidationError as e:
        raise SceneError(format_validation_error(e, getattr(model, "__single_plugin__", {}), model)) from None
    except RecursionError:
        raise SceneError("scene: nested too deeply (a recursive YAML alias?)") from None
    except Exception as e:  # a plugin validator that raised something else than ValueError
        raise SceneError(f"scene: validation failed unexpectedly ({type(e).__name__}: {' '.join(str(e).split())})") from None


def load_scene(path: str | Path, overrides: list[str] | tuple[str, ...] = (), registry: Any = None,
               values: dict[str, Any] | None = None) -> Any:
    """Read, override (``--set`` strings, then ``values``: dotted keys to Python values) and validate a
    scene file; the result is checked to survive being stored (:func:`check_round_trip`)."""
    data = read_scene_dict(path)
    for text in overrides:
        key, value = parse_override(text)
        set_dotted(data, key, value)
    for key, value in (values or {}).items():
        set_dotted(data, key, value)
    scene = validate_scene(data, registry)
    check_round_trip(scene, registry)
    return scene


def check_round_trip(scene: Any, registry: Any = None) -> None:
    """Raise ``SceneError`` unless ``scene`` reads back from its stored JSON as the same scene (what a
    resumed run rebuilds from)."""
    if getattr(scene, "_round_trip_checked", False):
        return  # checked when the scene was loaded: a scene is validated once per run (and once read back)
    text = scene.to_json()
    try:
        again = scene_from_json(text, registry)
    except SceneError as e:
        raise SceneError(f"scene: does not survive being stored in the run file ({e})") from None
    if again.to_json() != text:
        raise SceneError("scene: does not survive being stored in the run file (it reads back differently)")
    if hasattr(scene, "_round_trip_checked"):
        scene._round_trip_checked = True


def resolved_scheme(scene: Any, registry: Any = None) -> str:
    """The scheme a validated scene runs: ``numerics.scheme``, with ``auto`` resolved as the run resolves it
    (the rule's ``auto_scheme``, with the law built from the scene and the driver's class). Used where only
    the stored scene is at hand (``ep show`` of an older checkpoint, the pooling of runs by ``ep fss``)."""
    from types import SimpleNamespace

    from .registry import get_registry

    if scene.numerics.scheme != "auto":
        return str(scene.numerics.scheme)
    reg = registry or get_registry()
    rule = reg.get("rule", scene.rule.name)(scene.rule)
    ctx = SimpleNamespace(scene=scene, numerics=scene.numerics, lattice=scene.lattice,
                          shape=tuple(scene.lattice.shape), driver=reg.get("driver", scene.driver.name))
    return str(rule.auto_scheme(ctx))  # type: ignore[arg-type]  # the part of a Context auto_scheme reads


def scene_from_json(text: Any, registry: Any = None) -> Any:
    """Validate a scene stored as JSON text (as run files store it). A scene that stores back as the same
    text is known to survive being stored (validation is a function of its input), so
    :func:`check_round_trip` does not validate it again."""
    if isinstance(text, bytes):
        text = text.decode("utf-8", "replace")
    if not isinstance(text, str):
        raise SceneError(f"scene: should be JSON text, got {type(text).__name__}")
    try:
        data = json.loads(text)
    except (ValueError, RecursionError) as e:
        raise SceneError(f"scene: not valid JSON ({' '.join(str(e).split())})") from None
    scene = validate_scene(stored_defaults(data), registry)
    if hasattr(scene, "_round_trip_checked") and scene.to_json() == text:  # type: ignore[attr-defined]
        scene._round_trip_checked = True
    return scene


def stored_defaults(data: Any) -> Any:
    """A stored scene with the values its run used where today's defaults differ: a run file written
    before ``numerics.scheme`` existed ran forward Euler (today's default, ``auto``, may pick exact)."""
    num = data.get("numerics") if isinstance(data, dict) else None
    if isinstance(num, dict) and "scheme" not in num:
        data = {**data, "numerics": {**num, "scheme": "euler"}}
    return data
