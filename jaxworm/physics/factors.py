"""The paper's nine design factors: multiplication factors on a design's primary parameters.

Sun et al. (2022) section 5 studies nine design parameters, each as a factor on the original design
(1.0 = the prototype, 2.0 = double the original dimension). A factor here only rescales *primary*
fields of :class:`~jaxworm.physics.design.Design`; every stiffness, mass, inertia, force and length that
depends on them is recomputed by :func:`jaxworm.physics.model.derive`, so the laws below are the physics of
the sub-models, not separate fits. What each factor ``xi`` scales, and why (the paper states none of
these laws in closed form except the HUSM ones; each law below is jaxworm's, from the sub-model):

``coupler_wire_diameter``
    The torsion-spring wire diameter d. The coil diameter and turns stay, so the coupler rate
    k = E d^4 / (64 D n) ~ xi^4 and the wire mass and inertia ~ xi^2. The wire must stay thin enough
    to be coiled: spring index D/d >= :data:`MIN_SPRING_INDEX`.
``housing_thickness``
    The walls of the housing tube and of both casings (the tube, casing shells and casing end plates
    are one housing). In the paper's fixed 49 mm envelope the walls grow inwards; in the growing one
    the bores keep what they hold and the outer diameter grows by the walls. Axial stiffness E A / L
    and mass follow the ring area pi (D t - t^2). A wall must leave a bore for what passes it: the
    tube for the stack with its springs and the nuts, the casings for the stators and the screw.
``nut_support_thickness``
    The annular plate a holding nut bears on: plate bending stiffness ~ xi^3, mass ~ xi.
``tube_material``
    A category, not a factor: E, density and loss factor of the housing tube (the casings stay
    2A12). Stiffness E A / L, mass rho A L and the tube's share of the housing damping follow.
``nut_diameter``
    The clamping nut scaled in diameter with its thread: screw nominal diameter and nut outer
    diameter ~ xi (nut length and thread lead kept). The screw's E A ~ xi^2 (stress area), its mass
    ~ xi^2; the nut's mass ~ xi^2 and inertia ~ xi^4; the pitch radius sets the pitch angle
    (tan alpha = lead / (2 pi r) ~ 1/xi), the flank contact area ~ xi, the face friction radius ~ xi
    and the release load P1 ~ 1/xi; the bores around the screw follow it. The coupler coil sits
    around the screw, so its coil diameter scales with it too (k_c ~ 1/xi at a fixed wire): a fixed
    14 mm coil would touch a screw of 1.4 x 10 mm.
``thread_lead``
    The thread lead P (single start, so also the pitch): pitch angle, nut travel per radian
    p = P / (2 pi) ~ xi, ISO 724 pitch and minor diameters d - 0.65 P and d - 1.23 P (screw area,
    thread-teeth stiffness), the release load P1 and the self-locking margin tan rho' - tan alpha,
    which must stay > 0 (a lead that back-drives under load is no clamp).
``stack_diameter``
    The ring stack's outer diameter at a fixed OD/ID of 1.4 (paper: commercial stacks), so the
    ceramic area ~ xi^2: blocked force (at the stack's blocked stress, paper: force proportional to
    area) ~ xi^2, ceramic stiffness ~ xi^2, mass ~ xi^2, free stroke unchanged. The bond layers are
    interfaces of the same area (k_i0 ~ xi^2; their stiffening per newton is per unit pressure times
    area, unchanged); the steel end cap covers the ring (mass ~ xi^2); the preload stays the same
    fraction (~10 %) of the blocked force (~ xi^2). The stack's base contact is an interface of the
    ring's area too (its compliance ~ 1/xi^2; none in the prototype).
``stack_length``
    The stack length: free stroke ~ xi (paper: stroke proportional to length), ceramic stiffness
    E A / L ~ 1/xi, mass ~ xi. The bond layers lie between the discs as well as at the caps, so
    there are ~ xi times as many in series: k_i0 and its stiffening ~ 1/xi (the stack's one base
    contact stays). The tube, the screw and
    the screw span between the nuts get longer by the added stack length (:mod:`jaxworm.physics.geometry`),
    softening the tube and screw and adding their mass.
``stator_diameter``
    The HUSM stator diameter Du. The paper's empirical laws (Eqs. 11-12, :mod:`jaxworm.physics.motor`) are
    used as ratios to the prototype's own stator: torques (stall and rated) times
    T_b(Du) / T_b(Du_0), speeds (free and rated) times n_f(Du) / n_f(Du_0), applied to the prototype
    motor's measured-style curve (``husm_*`` in the design), so 1.0 is the prototype's motor itself.
    The motor mass follows Eq. 13 absolutely, the rotor inertia ~ M_u Du^2. The laws were fitted on
    motors of :data:`jaxworm.physics.motor.STATOR_DIAMETER_RANGE_MM`; outside it they are not extrapolated.
    The paper does not check the motor against the housing; here the stator must fit its casing
    (:mod:`jaxworm.physics.limits`), and the growing envelope widens the housing around a larger one.

The envelope (:func:`apply_factors`'s ``envelope``). With ``fixed`` (the paper's own study) a factor
resizes only the parts above and the housing stays the prototype's 49 mm x 210 mm, so a larger stator
or a thicker wall may no longer fit. With ``grow`` (the default) the parts around a resized part
follow it at the base design's clearances and wall thicknesses
(:func:`jaxworm.physics.geometry.grow_envelope`): the housing's outer diameter (tube and casings) by
as much as the diameter its largest part needs, the support plates' radius with the tube's bore, the
tube's length with the supports and nuts beside the stack; mass, stiffness and damping follow from
the grown parts. The two agree at the base design.

Everything else, the miscellaneous mass included, stays at the base design's value, so the total
mass is the sum of the parts and changes with the factors.

Continuous factors are applied with jnp arithmetic only (``jax.grad``, ``jvp`` and ``vmap`` go through
:func:`apply_factors`); the material is a host-side choice. Every factor has a model range
(:data:`FACTOR_RANGES`) and every load the model's load range (:data:`LOAD_RANGE_N`), checked by
:func:`range_problems` and :func:`load_problems`. Designs where the model does not hold are reported
by :func:`check_factors` (messages, for single runs and the CLI) and :func:`feasible` (a traceable
boolean, for a per-design status in batched sweeps); whether a design can be built, by
:func:`check_design` and :mod:`jaxworm.physics.limits`.
"""

from __future__ import annotations

from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np

from . import geometry, limits, motor
from .design import PROTOTYPE_BLOCKED_FORCE_N, Design
from .materials import MATERIALS, PROTOTYPE_TUBE_MATERIAL, get_material

#: The continuous factors, in the paper's order (Figs. 11-15 without the tube material).
CONTINUOUS_FACTORS = (
    "coupler_wire_diameter",
    "housing_thickness",
    "nut_support_thickness",
    "nut_diameter",
    "thread_lead",
    "stack_diameter",
    "stack_length",
    "stator_diameter",
)
#: All nine design factors of the paper; ``tube_material`` is a category (:data:`MATERIAL_NAMES`).
FACTOR_NAMES = CONTINUOUS_FACTORS[:3] + ("tube_material",) + CONTINUOUS_FACTORS[3:]
#: Tube materials known to the model; the prototype's is :data:`DEFAULT_MATERIAL`.
MATERIAL_NAMES = tuple(MATERIALS)
DEFAULT_MATERIAL = PROTOTYPE_TUBE_MATERIAL

#: Smallest coil-to-wire diameter ratio of a torsion spring that can be wound (:mod:`jaxworm.physics.limits`).
MIN_SPRING_INDEX = limits.MIN_SPRING_INDEX

#: The model range of every continuous factor (a multiplier on the prototype, ends included): where
#: its law was written. For all but the stator that is the range the paper's section 5 ran the factor
#: over (Figs. 11-15: 0.4..2.4, the nut and stack diameters 0.5..1.5), the one over which its law on
#: the primary fields was stated and used; the stator's is the range of the NUAA motor family on which
#: the HUSM laws (Eqs. 11-13) were fitted, 30..70 mm [est.] (the mass law has its minimum at 32 mm and
#: grows again below it, the torque law grows as Du^5.6), i.e. 30/42..70/42 of the prototype's 42 mm.
#: Outside it a factor is refused by the one-design commands (:func:`range_problems`, naming the range)
#: and its designs are ``infeasible`` in a batch.
FACTOR_RANGES: dict[str, tuple[float, float]] = {
    "coupler_wire_diameter": (0.4, 2.4),
    "housing_thickness": (0.4, 2.4),
    "nut_support_thickness": (0.4, 2.4),
    "nut_diameter": (0.5, 1.5),
    "thread_lead": (0.4, 2.4),
    "stack_diameter": (0.5, 1.5),
    "stack_length": (0.4, 2.4),
    "stator_diameter": tuple(x / Design().stator_diameter_mm for x in motor.STATOR_DIAMETER_RANGE_MM),
}

#: The model's load range (N, ends included). The upper end is the largest blocked force a stack
#: inside :data:`FACTOR_RANGES` has: the prototype's 3300 N (paper section 2) at the largest stack
#: diameter factor, 3300 x 1.5^2 = 7425 N. No design the model takes can push a larger load (it stalls
#: at every frequency: the stack cannot lift it), and the screw-nut contact law is drawn only up to the
#: largest force the stack pushes (:func:`jaxworm.physics.model.derive`'s PL), so beyond it the model
#: would extrapolate its contact law to answer a question whose answer is known (speed 0). Loads must be
#: finite; a negative load is a pull in the other direction (``direction``), not a load.
LOAD_RANGE_N: tuple[float, float] = (0.0, PROTOTYPE_BLOCKED_FORCE_N * FACTOR_RANGES["stack_diameter"][1] ** 2)


def range_problems(factors: Mapping | None = None) -> list[str]:
    """Continuous factors outside :data:`FACTOR_RANGES`, one message each naming the range.

    ``factors`` maps names to numbers or arrays (checked element-wise; a message says how many of
    how many fail). Unknown names and non-numbers are :func:`input_problems`' business: skipped here.
    """
    problems = []
    for name in [n for n in CONTINUOUS_FACTORS if n in (factors or {})]:
        try:
            xi = np.asarray(factors[name], dtype=float)
        except (TypeError, ValueError):
            continue
        lo, hi = FACTOR_RANGES[name]
        bad = ~((xi >= lo) & (xi <= hi))
        if np.any(bad):
            where = f" ({int(bad.sum())} of {bad.size} designs)" if bad.ndim and bad.size > 1 else ""
            problems.append(f"{name} = {_show(xi[bad] if bad.ndim else xi)} is outside the model's range "
                            f"{lo:.3g}..{hi:.3g} of the factor{where}")
    return problems


def in_range(factors: Mapping | None = None):
    """True where every continuous factor of ``factors`` lies inside :data:`FACTOR_RANGES` (numpy bool,
    broadcast over array factors): the batch form of :func:`range_problems`."""
    ok = np.asarray(True)
    for name in [n for n in CONTINUOUS_FACTORS if n in (factors or {})]:
        xi = np.asarray(factors[name], dtype=float)
        lo, hi = FACTOR_RANGES[name]
        ok = ok & (xi >= lo) & (xi <= hi)
    return ok


def range_margins(factors: Mapping | None = None) -> dict:
    """``{"<factor>_range": margin}`` of every continuous factor given: (x - lo) / lo below the range's
    middle, (hi - x) / hi above it -- the limit form of :data:`FACTOR_RANGES` (>= 0 inside, numpy,
    broadcast over array factors)."""
    out = {}
    for name in [n for n in CONTINUOUS_FACTORS if n in (factors or {})]:
        xi = np.asarray(factors[name], dtype=float)
        lo, hi = FACTOR_RANGES[name]
        out[f"{name}_range"] = np.minimum((xi - lo) / lo, (hi - xi) / hi)
    return out


def load_problems(loads_N, what: str = "load") -> list[str]:
    """Why loads (N; a number or a list) are outside :data:`LOAD_RANGE_N`: non-numbers, non-finite
    values, negative ones, ones above the range's top; empty when all are inside."""
    try:
        loads = np.atleast_1d(np.asarray(loads_N, dtype=float))
    except (TypeError, ValueError):
        return [f"{what} must be numbers in N, got {loads_N!r}"]
    lo, hi = LOAD_RANGE_N
    problems = []
    finite = np.isfinite(loads)
    if not np.all(finite):
        problems.append(f"{what} {_show(loads[~finite])} N: a load must be a finite number")
    loads = loads[finite]
    if np.any(loads < lo):
        problems.append(f"{what} {_show(loads[loads < lo])} N: loads must be >= {lo:g} N (the load's sense is "
                        "the direction, push or pull)")
    if np.any(loads > hi):
        problems.append(f"{what} {_show(loads[loads > hi])} N is above the model's load range {lo:g}..{hi:g} N "
                        "(the largest blocked force of a stack inside the factor ranges)")
    return problems


def check_loads(loads_N, what: str = "load") -> np.ndarray:
    """``loads_N`` as a 1-d float array, or a ``ValueError`` naming every problem (:func:`load_problems`)."""
    problems = load_problems(loads_N, what)
    if problems:
        raise ValueError("; ".join(problems))
    return np.atleast_1d(np.asarray(loads_N, dtype=float))


#: The primary fields each continuous factor scales, with the power of xi they scale by.
FACTOR_FIELDS: dict[str, tuple[tuple[str, float], ...]] = {
    "coupler_wire_diameter": (("coupler_wire_diameter_m", 1.0),),
    "housing_thickness": (("tube_wall_m", 1.0), ("casing_wall_m", 1.0)),
    "nut_support_thickness": (("nut_support_thickness_m", 1.0),),
    "nut_diameter": (("screw_diameter_m", 1.0), ("nut_outer_diameter_m", 1.0), ("coupler_coil_diameter_m", 1.0)),
    "thread_lead": (("thread_lead_m", 1.0),),
    "stack_diameter": (
        ("stack_outer_diameter_m", 1.0),
        ("bond_layer_stiffness_N_per_m", 2.0),
        ("stack_cap_mass_kg", 2.0),
        ("stack_preload_N", 2.0),
        ("stack_base_compliance_m_per_N", -2.0),
    ),
    "stack_length": (
        ("stack_length_m", 1.0),
        ("bond_layer_stiffness_N_per_m", -1.0),
        ("bond_layer_stiffening_per_m", -1.0),
    ),
    "stator_diameter": (("stator_diameter_mm", 1.0),),
}


def _material_fields(material: str) -> dict:
    mat = get_material(material)
    return {
        "tube_youngs_modulus_Pa": mat.youngs_modulus_Pa,
        "tube_density_kg_per_m3": mat.density_kg_per_m3,
        "tube_loss_factor": mat.loss_factor,
        "tube_poisson_ratio": mat.poisson_ratio,
        "tube_yield_strength_Pa": mat.yield_strength_Pa,
    }


def _split(factors: Mapping, material: str | None):
    """Continuous factors and the material out of ``factors`` (which may hold ``tube_material``)."""
    factors = dict(factors or {})
    if "tube_material" in factors:
        mat = factors.pop("tube_material")
        if material is not None and mat != material:
            raise ValueError(f"tube_material given twice: {mat!r} and {material!r}")
        material = mat
    unknown = sorted(set(factors) - set(CONTINUOUS_FACTORS))
    if unknown:
        raise ValueError(f"unknown design factor(s) {', '.join(map(repr, unknown))}; "
                         f"known factors: {', '.join(FACTOR_NAMES)}")
    return factors, material


from .choices import DEFAULT_ENVELOPE as DEFAULT_ENVELOPE  # noqa: E402  (how the housing follows the parts)
from .choices import ENVELOPES as ENVELOPES  # noqa: E402


def check_envelope(envelope: str) -> str:
    """``envelope`` if it is one of :data:`ENVELOPES`, else a ``ValueError`` naming them."""
    if envelope not in ENVELOPES:
        raise ValueError(f"unknown envelope {envelope!r}; use {' or '.join(map(repr, ENVELOPES))}")
    return envelope


def apply_factors(design: Design, factors: Mapping[str, float] | None = None, material: str | None = None,
                  envelope: str = DEFAULT_ENVELOPE) -> Design:
    """``design`` with its primary fields scaled by the design factors (see module docstring).

    ``factors`` maps factor names to multiplication factors (floats or arrays; missing ones are 1.0);
    ``material`` (or ``factors['tube_material']``) replaces the housing tube's material. ``envelope``
    says what the parts around a resized part do: ``grow`` (default) resizes the housing's diameter,
    the support plates and the tube's length to follow the parts at the base design's clearances and
    wall thicknesses (:func:`jaxworm.physics.geometry.grow_envelope`); ``fixed`` keeps the base's
    envelope (the paper's 49 mm housing: thicker walls grow inwards, a larger stator does not fit, see
    :mod:`jaxworm.physics.limits`). The two agree for the base design itself. Pure jnp for the
    continuous factors; no range checks here (see :func:`check_factors` and :func:`feasible`).
    """
    check_envelope(envelope)
    changes, scaled = factor_changes(design, factors, material)
    if not changes:
        return design
    out = design.replace(**changes)
    return geometry.grow_envelope(design, out) if envelope == "grow" and scaled else out


def factor_changes(design: Design, factors: Mapping[str, float] | None = None,
                   material: str | None = None) -> tuple[dict, bool]:
    """The fields :func:`apply_factors` sets before the envelope follows, ``{field: value}``, and whether
    any continuous factor scaled a part (only then does a ``grow`` envelope move)."""
    factors, material = _split(factors, material)
    scale: dict[str, object] = {}
    for name, xi in factors.items():
        xi = jnp.asarray(xi, dtype=float) if not isinstance(xi, (int, float)) else float(xi)
        for field, power in FACTOR_FIELDS[name]:
            scale[field] = scale.get(field, 1.0) * (xi if power == 1.0 else xi**power)
    changes = {field: getattr(design, field) * s for field, s in scale.items()}
    if material is not None:
        changes.update(_material_fields(material))
    return changes, bool(scale)


def _limit_message(name: str, value, allowed) -> str:
    """``what: value > allowed unit`` of a limit that does not hold (:mod:`jaxworm.physics.limits`)."""
    lim = limits.BY_NAME[name]
    v, a = np.ravel(np.asarray(value, float) / lim.scale), np.ravel(np.asarray(allowed, float) / lim.scale)
    broken = ">=" if lim.lower else "<="
    unit = "" if lim.unit == "-" else f" {lim.unit}"
    return f"{name} ({lim.what}): {_show(v)}{unit} where it must be {broken} {_show(a)}{unit}"


def constraint_margins(d: Design) -> dict:
    """Margins of the limits where the model holds (> 0 when a limit holds), keyed by a message: every
    dimension > 0 and every ``model`` limit of :mod:`jaxworm.physics.limits`.

    Traceable: each value is a jnp array of the design's batch shape.
    """
    out = dict(limits.positive_dimensions(d))
    evaluated = limits.evaluate(d)
    for name in limits.MODEL_LIMITS:
        value, allowed = evaluated[name]
        out[f"{name} ({limits.BY_NAME[name].what})"] = limits.margin(value, allowed, limits.BY_NAME[name].lower)
    return out


@jax.jit
def feasible(design: Design):
    """True where the model holds for a design (jnp bool, traceable, batch-shaped): every dimension > 0
    and every ``model`` limit of :mod:`jaxworm.physics.limits` (:func:`jaxworm.physics.limits.valid`).

    Compiled, so that a batch is one program rather than one small compilation per operation.
    """
    return limits.valid(design)


def input_problems(factors: Mapping | None = None, material: str | None = None) -> list[str]:
    """Problems that make a set of factors unreadable: unknown names, non-numbers, unknown material.

    Values out of their physical range are not reported here (see :func:`check_factors`): in a
    batched sweep those designs get a status instead of stopping the sweep.
    """
    problems: list[str] = []
    factors = dict(factors or {})
    if "tube_material" in factors:
        mat = factors.pop("tube_material")
        if material is not None and mat != material:
            problems.append(f"tube_material given twice: {mat!r} and {material!r}")
        material = mat
    for name in sorted(set(factors) - set(CONTINUOUS_FACTORS)):
        problems.append(f"unknown design factor {name!r}; known factors: {', '.join(FACTOR_NAMES)}")
    for name in [n for n in CONTINUOUS_FACTORS if n in factors]:
        try:
            xi = np.asarray(factors[name], dtype=float)
        except (TypeError, ValueError):
            problems.append(f"{name} must be a number, got {factors[name]!r}")
            continue
        if not np.all(np.isfinite(xi)):
            problems.append(f"{name} must be a finite number, got {_show(xi)}")
    if material is not None and material not in MATERIALS:
        problems.append(f"unknown tube material {material!r}; known materials: {', '.join(MATERIAL_NAMES)}")
    return problems


def _where(bad) -> str:
    return f" ({int(bad.sum())} of {bad.size} designs)" if bad.ndim and bad.size > 1 else ""


def check_factors(factors: Mapping[str, float] | None = None, material: str | None = None, *,
                  base: Design | None = None, envelope: str = DEFAULT_ENVELOPE) -> list[str]:
    """Problems with a set of design factors (empty when the model takes them), as readable messages.

    Checks the names, that every factor is a finite positive number inside its model range
    (:data:`FACTOR_RANGES`), the material, and then every limit where the model holds (the ``model``
    limits of :mod:`jaxworm.physics.limits`) of the design they give (applied to ``base``, the
    prototype by default, with ``envelope``). Array factors are checked element-wise; a message names
    how many elements fail. Whether the design can be built is :func:`check_design`'s question.
    """
    from .prototype import PROTOTYPE

    problems = input_problems(factors, material)
    if problems:
        return problems
    check_envelope(envelope)
    factors, material = _split(factors, material)
    clean = {name: np.asarray(factors[name], dtype=float) for name in CONTINUOUS_FACTORS if name in factors}
    for name, xi in clean.items():
        if np.any(xi <= 0.0):
            problems.append(f"{name} must be a factor > 0, got {_show(xi)}")
    if problems:
        return problems
    problems = range_problems(clean)
    if problems:
        return problems
    design = apply_factors(PROTOTYPE if base is None else base, clean, material, envelope)
    for message, value in limits.positive_dimensions(design).items():
        bad = ~(np.asarray(value) > 0.0)
        if np.any(bad):
            problems.append(f"{message}{_where(bad)}")
    evaluated = limits.evaluate(design)
    for name in limits.MODEL_LIMITS:
        value, allowed = (np.asarray(x, float) for x in evaluated[name])
        bad = ~(np.asarray(limits.margin(value, allowed, limits.BY_NAME[name].lower)) > 0.0)
        if np.any(bad):
            if bad.ndim:
                value, allowed = np.broadcast_to(value, bad.shape)[bad], np.broadcast_to(allowed, bad.shape)[bad]
            problems.append(_limit_message(name, value, allowed) + _where(bad))
    return problems


def unbuildable_problem(design: Design, load_N=None) -> str | None:
    """One line naming the binding limit (and how many others fail) of one design that cannot be built
    at ``load_N`` (None: the design alone, :mod:`jaxworm.physics.limits`), or None when it can be."""
    rows = limits.table(design, 0.0 if load_N is None else float(np.max(load_N)))
    broken = sorted((r for r in rows if not r["holds"]), key=lambda r: r["margin"])
    if not broken:
        return None
    worst = broken[0]
    value, allowed = worst["value"] * limits.BY_NAME[worst["name"]].scale, worst["allowed"] * limits.BY_NAME[
        worst["name"]].scale
    at = "" if load_N is None else f" at {float(np.max(load_N)):g} N"
    others = ""
    if len(broken) > 1:
        others = f"; {len(broken) - 1} more limit(s) fail: {', '.join(r['name'] for r in broken[1:])}"
    return (f"the design cannot be built{at}: binding limit {_limit_message(worst['name'], value, allowed)}, "
            f"margin {worst['margin']:.3g}{others} (jaxworm check lists every limit)")


def check_design(factors: Mapping[str, float] | None = None, material: str | None = None, *,
                 base: Design | None = None, envelope: str = DEFAULT_ENVELOPE, load_N=None) -> list[str]:
    """:func:`check_factors`, then whether the one design the factors give can be built at ``load_N``
    (every limit of :mod:`jaxworm.physics.limits`, :func:`unbuildable_problem`)."""
    from .prototype import PROTOTYPE

    problems = check_factors(factors, material, base=base, envelope=envelope)
    if problems:
        return problems
    factors, material = _split(factors, material)
    design = apply_factors(PROTOTYPE if base is None else base, factors, material, envelope)
    problem = unbuildable_problem(design, load_N)
    return [problem] if problem else []


def _show(x) -> str:
    x = np.ravel(np.asarray(x, dtype=float))
    if x.size == 1:
        return f"{x[0]:g}"
    head = ", ".join(f"{v:g}" for v in x[:4])
    return f"[{head}{', ...' if x.size > 4 else ''}]"


def require_feasible(factors: Mapping[str, float] | None = None, material: str | None = None, *,
                     base: Design | None = None, envelope: str = DEFAULT_ENVELOPE) -> Design:
    """The design the factors give, or a ``ValueError`` listing every problem where the model does not
    hold (:func:`check_factors`)."""
    from .prototype import PROTOTYPE

    problems = check_factors(factors, material, base=base, envelope=envelope)
    if problems:
        raise ValueError("; ".join(problems))
    return apply_factors(PROTOTYPE if base is None else base, factors, material, envelope)


def require_buildable(factors: Mapping[str, float] | None = None, material: str | None = None, *,
                      base: Design | None = None, envelope: str = DEFAULT_ENVELOPE, load_N=None) -> Design:
    """The design the factors give, or a ``ValueError`` naming every problem and the binding limit of
    a design that cannot be built at ``load_N`` (:func:`check_design`; for single runs)."""
    from .prototype import PROTOTYPE

    problems = check_design(factors, material, base=base, envelope=envelope, load_N=load_N)
    if problems:
        raise ValueError("; ".join(problems))
    return apply_factors(PROTOTYPE if base is None else base, factors, material, envelope)


def parse_setting(text: str) -> tuple[str, float | str]:
    """``FACTOR=VALUE`` (e.g. ``stack_length=1.2`` or ``tube_material=2A12``) as a (name, value) pair."""
    name, sep, value = text.partition("=")
    name, value = name.strip().replace("-", "_"), value.strip()
    if not sep or not name or not value:
        raise ValueError(f"a setting is FACTOR=VALUE, got {text!r}")
    if name == "tube_material":
        return name, value
    if name not in CONTINUOUS_FACTORS:
        raise ValueError(f"unknown design factor {name!r} in {text!r}; known factors: {', '.join(FACTOR_NAMES)}")
    try:
        return name, float(value)
    except ValueError:
        raise ValueError(f"{name} needs a number, got {value!r}") from None


def settings_factors(settings: list[str] | None) -> tuple[dict, str | None]:
    """(continuous factors, material or None) of repeated ``FACTOR=VALUE`` settings (names and
    numbers checked, a factor set twice refused; values are :func:`check_factors`' business)."""
    factors: dict[str, float | str] = {}
    for text in settings or []:
        name, value = parse_setting(text)
        if name in factors:
            raise ValueError(f"{name} is set twice")
        factors[name] = value
    material = factors.pop("tube_material", None)
    return factors, (None if material is None else str(material))


def design_from_settings(settings: list[str] | None, base: Design | None = None, *,
                         envelope: str = DEFAULT_ENVELOPE, load_N=None) -> tuple[Design, str]:
    """The design that repeated ``--set FACTOR=VALUE`` options describe, and its tube material.

    Every factor not named stays 1.0 and the material the base design's (the prototype's ``45_steel``
    unless ``tube_material=...`` is given); ``envelope`` as in :func:`apply_factors`. Raises
    ``ValueError`` naming every problem: unknown factors, repeated ones, non-positive or out-of-range
    values, and a design that cannot be built at ``load_N`` (its binding limit; :func:`require_buildable`).
    """
    factors, material = settings_factors(settings)
    design = require_buildable(factors, material, base=base, envelope=envelope, load_N=load_N)
    return design, (DEFAULT_MATERIAL if material is None else str(material))


def describe_law(name: str) -> str:
    """The fields a factor scales and their powers, e.g. ``stack_length_m * xi``."""
    if name == "tube_material":
        return ("tube_youngs_modulus_Pa, tube_density_kg_per_m3, tube_loss_factor, tube_poisson_ratio, "
                "tube_yield_strength_Pa := the material's")
    terms = []
    for field, power in FACTOR_FIELDS[name]:
        terms.append(f"{field} * xi" + ("" if power == 1.0 else f"^{power:g}"))
    return ", ".join(terms)


def factor_base_value(name: str, design: Design | None = None) -> float:
    """The base design's value of the (first) field a factor scales, for labels."""
    from .prototype import PROTOTYPE

    d = PROTOTYPE if design is None else design
    field = FACTOR_FIELDS[name][0][0]
    return float(getattr(d, field))


__all__ = [
    "CONTINUOUS_FACTORS",
    "FACTOR_RANGES",
    "LOAD_RANGE_N",
    "DEFAULT_MATERIAL",
    "FACTOR_FIELDS",
    "FACTOR_NAMES",
    "MATERIAL_NAMES",
    "MIN_SPRING_INDEX",
    "apply_factors",
    "check_design",
    "check_envelope",
    "check_factors",
    "check_loads",
    "in_range",
    "load_problems",
    "range_margins",
    "range_problems",
    "constraint_margins",
    "describe_law",
    "design_from_settings",
    "factor_base_value",
    "ENVELOPES",
    "DEFAULT_ENVELOPE",
    "feasible",
    "input_problems",
    "parse_setting",
    "require_buildable",
    "require_feasible",
    "settings_factors",
    "unbuildable_problem",
]
