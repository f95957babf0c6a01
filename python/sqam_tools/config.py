"""Load and validate ``config/am.yaml`` into the C++ settings structs.

``load_config(source)`` accepts a path (str / Path) or an already-parsed dict and returns the
validated configuration as a nested dict in the YAML's units. ``to_settings(cfg)`` converts it
to :class:`sqam_tools._core.AMSettings` (SI units, radians: ``*_deg`` keys are converted).

One table, :data:`SCHEMA`, drives both: every entry names the YAML key, the C++ field it fills,
its type and shape and its range. A test checks that the table covers every field the C++
structs expose (``_fields``), so neither can drift. Errors are ``ValueError`` naming the file,
the full key path and the value, e.g. ``am.yaml: arm.link_lengths[1] = -0.3 must be > 0``.
"""
from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import yaml

from . import _core

# config/am.yaml is installed into the package (bindings/CMakeLists.txt); in a source checkout
# the repository's copy is used.
_PKG_CONFIG = Path(__file__).resolve().parent / "data" / "am.yaml"
DEFAULT_CONFIG = _PKG_CONFIG if _PKG_CONFIG.exists() else Path(__file__).resolve().parents[2] / "config" / "am.yaml"


@dataclass(frozen=True)
class Field:
    section: str
    key: str  # YAML key
    cpp: str  # C++ field name in the section's struct
    size: int  # 0 = scalar
    kind: str = "float"  # float | int | spin
    check: str = "pos"  # pos | nonneg | finite | eps | unit | ge1
    deg: bool = False  # YAML value in degrees, C++ in radians


def _F(section, key, size=0, check="pos", kind="float", cpp=None, deg=False):
    return Field(section, key, cpp or (key[:-4] if deg else key), size, kind, check, deg)


SCHEMA: tuple[Field, ...] = (
    _F("vehicle", "mass"),
    _F("vehicle", "inertia", 3),
    _F("vehicle", "gravity"),
    _F("vehicle", "arm_length"),
    _F("vehicle", "tilt_deg", check="finite", deg=True),
    _F("vehicle", "drag_coefficient", check="nonneg"),
    _F("vehicle", "rotor_azimuth_deg", 6, check="finite", deg=True),
    _F("vehicle", "rotor_spin", 6, kind="spin", check="finite"),
    _F("vehicle", "thrust_min", check="nonneg"),
    _F("vehicle", "thrust_max"),
    _F("vehicle", "gimbal_cos_min"),
    _F("propellers", "semi_axes", 3),
    _F("propellers", "eps", 2, check="eps"),
    _F("propellers", "height", check="finite"),
    _F("arm", "mount", 3, check="finite"),
    _F("arm", "link_lengths", 2),
    _F("arm", "link_half_widths", 2),
    _F("arm", "link_eps", 2, check="eps"),
    _F("arm", "link_masses", 2, check="nonneg"),
    _F("arm", "eef_mass", check="nonneg"),
    _F("arm", "joint_min_deg", 3, check="finite", deg=True),
    _F("arm", "joint_max_deg", 3, check="finite", deg=True),
    _F("arm", "joint_speed_max", 3),
    _F("controller", "rate_hz"),
    _F("controller", "Kp", 6),
    _F("controller", "Kd", 6),
    _F("controller", "dob_a0", 6),
    _F("controller", "dob_a1", 6),
    _F("controller", "dob_eps", 6, check="unit"),
    _F("controller", "alpha_co"),
    _F("controller", "sigma_co", check="nonneg"),
    _F("controller", "Q_q", 6),
    _F("controller", "Q_theta_ddot", 3),
    _F("controller", "Gamma_q", 6),
    _F("controller", "Gamma_theta", 3),
    _F("controller", "dob_strict_conditions", kind="bool", check="finite"),
    _F("planner", "alpha"),
    _F("planner", "T_d"),
    _F("planner", "d0"),
    _F("planner", "k_min"),
    _F("planner", "k_max"),
    _F("planner", "K_tgt", 3),
    _F("planner", "hover_height", check="finite"),
    _F("plant", "substeps", kind="int"),
    _F("plant", "motor_time_constant"),
    _F("plant", "servo_gain"),
    _F("plant", "servo_time_constant"),
)
SECTIONS = ("vehicle", "propellers", "arm", "controller", "planner", "plant")

#: The Python-only sections: ``timing:`` (limits of the trajectory timing, sqam_tools.timing; MATH.md
#: 10) and ``barrier:`` (how the mission gives the scene to the controller). No C++ struct holds
#: them, so they are kept apart from SCHEMA, whose coverage of the C++ fields a test checks; they
#: are validated by the same rules.
TIMING_SCHEMA: tuple[Field, ...] = (
    _F("timing", "base_speed_max"),
    _F("timing", "base_acceleration_max"),
    _F("timing", "vertical_speed_max"),
    _F("timing", "vertical_acceleration_max"),
    _F("timing", "yaw_rate_max"),
    _F("timing", "yaw_acceleration_max"),
    _F("timing", "joint_speed_max", 3),
    _F("timing", "joint_acceleration_max", 3),
    _F("timing", "thrust_margin", check="nonneg"),
    _F("timing", "grid_step"),
    _F("timing", "near_clearance", check="nonneg"),
    _F("timing", "near_speed_max"),
    # barrier: how the controller's HOCBF sees the scene (sqam_tools.geometry.barrier_pieces; Python only)
    _F("barrier", "obstacle_max_aspect", check="ge1"),
)
PY_SECTIONS = ("timing", "barrier")

#: Sections that fill a bound C++ settings struct field by field: ``safety:`` (the controller's
#: SafetySettings, controller.hpp) and ``local_planner:`` (LocalPlannerSettings,
#: planar_planner.hpp; its Table 2 fields d0, k_min, k_max, K_tgt come from ``planner:``). Every
#: key is optional: a missing one keeps the struct's C++ default, read from the binding and never
#: restated in Python. A value's type follows its default (bool, integer, number, 3-vector); the
#: ranges are the C++ ``validate()``'s, whose message names the field as the YAML spells it.
STRUCT_SECTIONS: dict[str, tuple[str, tuple[str, ...]]] = {
    "safety": ("SafetySettings", ()),
    "local_planner": ("LocalPlannerSettings", ("d0", "k_min", "k_max", "K_tgt", "alpha")),
}

_CHECKS: dict[str, tuple[Callable[[float], bool], str]] = {
    "pos": (lambda v: v > 0, "must be > 0"),
    "nonneg": (lambda v: v >= 0, "must be >= 0"),
    "finite": (lambda v: True, "must be finite"),
    "eps": (lambda v: _core.EPS_MIN <= v <= _core.EPS_MAX, f"must be in [{0.1}, {2.0}]"),
    "unit": (lambda v: 0 < v < 1, "must be in (0, 1)"),
    "ge1": (lambda v: v >= 1, "must be >= 1"),
}


def _fail(src: str, path: str, value: Any, msg: str):
    raise ValueError(f"{src}: {path} = {value!r} {msg}")


def _number(src, path, v, int_range: tuple[int, int] | None, overflow_msg: str):
    """A YAML number: an int within `int_range` when given, else a float (an int beyond the double
    range fails with `overflow_msg`); bools and strings are refused."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        _fail(src, path, v, "must be a number")
    if int_range is not None:
        if not isinstance(v, int):
            _fail(src, path, v, "must be an integer")
        if not int_range[0] <= v <= int_range[1]:
            _fail(src, path, v, f"must be in [{int_range[0]}, {int_range[1]}]")
        return int(v)
    try:
        return float(v)
    except OverflowError:
        _fail(src, path, v, overflow_msg)


def _scalar(src, path, v, f: Field):
    if f.kind == "bool":
        if not isinstance(v, bool):
            _fail(src, path, v, "must be true or false")
        return v
    v = _number(src, path, v, (1, 1000) if f.kind == "int" else None, "must be finite")
    if f.kind == "int":
        return v
    if not math.isfinite(v):
        _fail(src, path, v, "must be finite")
    if f.kind == "spin" and v not in (-1.0, 1.0):
        _fail(src, path, v, "must be -1 or +1")
    ok, msg = _CHECKS[f.check]
    if not ok(v):
        _fail(src, path, v, msg)
    return v


class NumberLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """SafeLoader that also reads ``1e308``, ``1e-3``, ``-2E+5`` (no dot) as floats. On libyaml's
    parser (PyYAML's CSafeLoader, the same documents ~10x faster: config/am.yaml 51 -> 4.8 ms)
    where PyYAML was built with it, the pure-Python SafeLoader otherwise; the resolvers below are
    Python either way.

    YAML 1.1's float pattern (PyYAML's resolver) needs a dot and a signed exponent, so those
    plain scalars would load as strings; YAML 1.2 (core schema) and every programming language
    read them as numbers. Quoted scalars stay strings; ``.inf`` / ``.nan`` load as before (the
    validators reject non-finite values naming the field)."""


# Resolvers are tried in insertion order per first character; the extra float pattern only
# matches what YAML 1.1 leaves as a string (digits, optional dot, mandatory exponent).
NumberLoader.yaml_implicit_resolvers = {k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
NumberLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def parse_yaml(text: str):
    """Parsed YAML text with :class:`NumberLoader` (raises yaml.YAMLError when malformed)."""
    return yaml.load(text, Loader=NumberLoader)


def read_yaml(path: str | os.PathLike):
    """Parsed YAML of a file (:class:`NumberLoader`: ``1e-3`` is a number); a ValueError naming
    the file for malformed YAML or a non-UTF-8 file."""
    p = Path(path)
    try:
        with open(p, encoding="utf-8") as fh:
            return yaml.load(fh, Loader=NumberLoader)
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ValueError(f"{p.name}: malformed YAML: {exc}") from None


def read_source(source, dict_label: str):
    """(raw data, label for messages) of a dict (labelled `dict_label`) or a YAML file (its name)."""
    if isinstance(source, dict):
        return source, dict_label
    p = Path(source)
    return read_yaml(p), p.name


def load_config(source: str | os.PathLike | dict | None = None) -> dict:
    """Validated configuration (nested dict, YAML units). ``None`` loads the packaged default."""
    if source is None:
        source = DEFAULT_CONFIG
    raw, src = read_source(source, "config")
    if not isinstance(raw, dict):
        raise ValueError(f"{src}: top level must be a mapping of sections {SECTIONS}")
    allowed = SECTIONS + PY_SECTIONS + tuple(STRUCT_SECTIONS)
    for sec in raw:
        if sec not in allowed:
            raise ValueError(f"{src}: unknown key {sec!r} (expected one of {', '.join(allowed)})")
    out: dict[str, dict] = {}
    for sec in SECTIONS + PY_SECTIONS:
        body = raw.get(sec)
        if not isinstance(body, dict):
            raise ValueError(f"{src}: section {sec!r} is missing or not a mapping")
        fields = [f for f in SCHEMA + TIMING_SCHEMA if f.section == sec]
        known = [f.key for f in fields]
        for k in body:
            if k not in known:
                raise ValueError(f"{src}: unknown key {sec}.{k} (expected one of {', '.join(known)})")
        out[sec] = {}
        for f in fields:
            path = f"{sec}.{f.key}"
            if f.key not in body:
                raise ValueError(f"{src}: missing key {path}")
            v = body[f.key]
            if f.size == 0:
                out[sec][f.key] = _scalar(src, path, v, f)
            else:
                if not isinstance(v, (list, tuple)) or len(v) != f.size:
                    _fail(src, path, v, f"must be a list of {f.size} numbers")
                out[sec][f.key] = [_scalar(src, f"{path}[{i}]", x, f) for i, x in enumerate(v)]
    for sec in STRUCT_SECTIONS:
        out[sec] = _struct_section(src, sec, raw.get(sec))
    _cross_checks(src, out)
    return out


def struct_defaults(section: str) -> dict:
    """The C++ defaults of a :data:`STRUCT_SECTIONS` section's keys (from the binding)."""
    cls_name, excluded = STRUCT_SECTIONS[section]
    st = getattr(_core, cls_name)()
    return {k: _plain(getattr(st, k)) for k in getattr(_core, cls_name)._fields if k not in excluded}


def _plain(v):
    if isinstance(v, (bool, int, float)):
        return v
    return [float(x) for x in v]  # a fixed-size Eigen vector


def _struct_section(src: str, sec: str, body) -> dict:
    """A STRUCT_SECTIONS section: the C++ defaults, with the YAML's keys (type-checked) over them."""
    cls_name, excluded = STRUCT_SECTIONS[sec]
    out = struct_defaults(sec)
    if body is None:
        return out
    if not isinstance(body, dict):
        raise ValueError(f"{src}: section {sec!r} must be a mapping of {cls_name} fields")
    for k, v in body.items():
        if k in excluded:
            raise ValueError(f"{src}: {sec}.{k} is set in the planner: section (Table 2), not here")
        if k not in out:
            raise ValueError(f"{src}: unknown key {sec}.{k} (expected one of {', '.join(out)})")
        out[k] = _struct_value(src, f"{sec}.{k}", v, out[k])
    st = getattr(_core, cls_name)()
    for k, v in out.items():
        setattr(st, k, v)
    try:
        st.validate()
    except ValueError as exc:
        raise ValueError(f"{src}: {exc}") from None
    return out


def _struct_value(src: str, path: str, v, default):
    """A struct field's YAML value, typed like its C++ default: bool, int, a number (NaN is
    refused here; infinities and ranges are left to the C++ validate()), or a list of numbers."""
    if isinstance(default, bool):
        if not isinstance(v, bool):
            _fail(src, path, v, "must be true or false")
        return v
    if isinstance(default, list):
        if not isinstance(v, (list, tuple)) or len(v) != len(default):
            _fail(src, path, v, f"must be a list of {len(default)} numbers")
        return [_struct_value(src, f"{path}[{i}]", x, 0.0) for i, x in enumerate(v)]
    v = _number(src, path, v, (-2**31, 2**31 - 1) if isinstance(default, int) else None,
                "must be a finite number or .inf")
    if isinstance(default, int):
        return v
    if math.isnan(v):
        _fail(src, path, v, "must be a number (not .nan)")
    return v


def _cross_checks(src: str, c: dict) -> None:
    v, a, ctl = c["vehicle"], c["arm"], c["controller"]
    if not v["thrust_max"] > v["thrust_min"]:
        _fail(src, "vehicle.thrust_max", v["thrust_max"], f"must be > vehicle.thrust_min = {v['thrust_min']}")
    if not v["gimbal_cos_min"] < 0.5:
        _fail(src, "vehicle.gimbal_cos_min", v["gimbal_cos_min"], "must be < 0.5")
    if not abs(v["tilt_deg"]) < 90:
        _fail(src, "vehicle.tilt_deg", v["tilt_deg"], "must be in (-90, 90)")
    for i in range(3):
        if not a["joint_max_deg"][i] > a["joint_min_deg"][i]:
            _fail(src, f"arm.joint_max_deg[{i}]", a["joint_max_deg"][i], f"must be > arm.joint_min_deg[{i}]")
    tm = c["timing"]
    for i in range(3):
        if not tm["joint_speed_max"][i] <= a["joint_speed_max"][i]:
            _fail(src, f"timing.joint_speed_max[{i}]", tm["joint_speed_max"][i],
                  f"must be <= arm.joint_speed_max[{i}] = {a['joint_speed_max'][i]!r} (the servo's rate limit)")
    if not 2.0 * tm["thrust_margin"] < v["thrust_max"] - v["thrust_min"]:
        _fail(src, "timing.thrust_margin", tm["thrust_margin"],
              f"must be < half the thrust range (vehicle.thrust_max - vehicle.thrust_min = "
              f"{v['thrust_max'] - v['thrust_min']!r})")
    m_arm = sum(a["link_masses"]) + a["eef_mass"]
    if not m_arm < v["mass"]:
        _fail(src, "arm.link_masses", a["link_masses"],
              f"with arm.eef_mass = {a['eef_mass']!r} (arm mass {m_arm!r}) must be < vehicle.mass = {v['mass']!r}")
    for i in range(6):
        r = ctl["dob_a0"][i] / ctl["dob_a1"][i] / ctl["dob_a1"][i]  # no OverflowError for huge a1
        if ctl["dob_strict_conditions"] and not r > 0.5:  # eq. 15 condition (Table 2 violates it)
            _fail(src, f"controller.dob_a0[{i}]", ctl["dob_a0"][i],
                  f"with controller.dob_a1[{i}] = {ctl['dob_a1'][i]!r} gives a0/a1^2 = {r:.4g}; "
                  "eq. 15 needs a0/a1^2 > 1/2")


def _fill(sub, cfg: dict, sec: str):
    """The C++ struct `sub` with the validated section `sec` of `cfg` (SI units, radians)."""
    for f in (f for f in SCHEMA if f.section == sec):
        val = cfg[sec][f.key]
        if f.deg:
            val = [math.radians(x) for x in val] if f.size else math.radians(val)
        setattr(sub, f.cpp, val)
    return sub


def to_settings(cfg: dict | str | os.PathLike | None = None) -> "_core.AMSettings":
    """The flight model's C++ settings (SI units, radians) from a validated config (or anything
    load_config takes): every section but ``plant:`` (:func:`plant_settings`)."""
    cfg = load_config(cfg)  # dicts are re-validated too: cheap and safe
    s = _core.AMSettings()
    for sec in s._fields:
        setattr(s, sec, _fill(getattr(s, sec), cfg, sec))
    s.validate()
    return s


def plant_settings(cfg: dict | str | os.PathLike | None = None) -> "_core.PlantSettings":
    """The simulator's C++ ``PlantSettings`` from the config's ``plant:`` section (motor and
    servo dynamics, RK4 substeps: what the simulated robot has and the flight model does not)."""
    cfg = load_config(cfg)
    s = _fill(_core.PlantSettings(), cfg, "plant")
    s.validate()
    return s


def default_config_path() -> Path:
    return DEFAULT_CONFIG
