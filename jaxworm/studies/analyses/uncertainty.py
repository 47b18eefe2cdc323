"""Uncertainty bands: the prototype's predictions with every estimated parameter drawn at once.

The paper prints neither its stack's measured stiffness, nor its motors' curves, nor most
dimensions, so the model's prototype rests on estimates (``[est.]`` in :mod:`jaxworm.physics.design`) and
two fits. :data:`ESTIMATES` is the one table of their ranges, each with its source. :func:`draw`
draws the estimates jointly on a scrambled Sobol' sequence (:func:`jaxworm.studies.sweeps.sampling.sample`, N a
power of two, so the sequence keeps its balance properties), log-uniform between the bounds (every
parameter is positive and most ranges span a ratio rather than a difference). Each drawn model is a
prototype consistent with what the paper measured: its miscellaneous mass closes the parts on the
measured 0.82 kg (floored at zero), its stack keeps the paper's 3300 N blocked force, its motor
is its own (the stator laws' reference is the drawn stator).

:func:`study` then runs, for every drawn model, peak-over-frequency runs
(:func:`jaxworm.studies.sweeps.sweep.run_designs`: the sweeps' chunks, workers and resumable store): the
speed-load curve (percentile bands over the models) and small one-factor sweeps at 300, 500 and
700 N from which every section-5 finding of the paper (:data:`FINDINGS`, the rows of
``results/README.md``) is checked as a small function of the power densities; the fraction of
drawn models in which a finding holds says how robust it is to what the paper did not print.
Bands and findings are taken over the drawn models that reproduce the prototype's measured speed
at 500 N (:data:`CONDITION`; the draws are not refitted, so this rejection step is what ties them
to the measurement), and the bands over all draws are kept beside. A finding is counted only over
models where every run it needs was usable (status ``ok`` or ``not_steady``, as
:func:`~jaxworm.engine.peak.peak_over_frequency` accepts).

Beside the hard cut every draw is weighed by the likelihood of the prototype's measured points
(:data:`MEASURED_POINTS`: the speed at 500 N, the rated and the stall load, each with its band as a
95 % interval; :func:`likelihood_weights`), with the effective sample size of the weights
(:func:`effective_sample_size`). The stall fit fixes how much compliance the loop has beyond its
modelled parts, not where it sits: with ``placements`` each draw shares its bond layers' compliance
anew among the bond layers, the support plate's rim, the housing joints and the stack's base
(:func:`place_compliance`, the alternatives' ranges and sources in :data:`ESTIMATES`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from jaxworm.engine import timestep
from jaxworm.engine.defaults import DEFAULT_CHUNK_POINTS, DEFAULT_REFINE_POINTS
from jaxworm.engine.observables import STATUS, usable_status
from jaxworm.physics import factors as fct
from jaxworm.physics import geometry, stack
from jaxworm.physics.design import PROTOTYPE_MASS_KG, Design

from ..sweeps.defaults import UNCERTAINTY_GRID_HZ as GRID_HZ  # each peak search's coarse grid (Hz)
from ..sweeps.sampling import sample, unit_box

#: The paper's stack blocked force (section 2), kept by every drawn stack.
BLOCKED_FORCE_N = 3300.0


@dataclasses.dataclass(frozen=True)
class Estimate:
    """The range of one estimated Design field and where it comes from.

    ``low == high`` marks a value held fixed (the reason in ``source``). With ``relative_to`` the
    bounds are fractions of another drawn field (a rated point below its stall or free point). A
    ``placement`` is one of the alternative places of the loop's compliance (:func:`place_compliance`):
    drawn only when the placements are asked for, and not from its range alone (the range bounds it).
    """

    field: str
    low: float
    high: float
    source: str
    relative_to: str | None = None
    placement: bool = False


#: Every ``[est.]`` and ``fit`` value of :class:`~jaxworm.physics.design.Design`, with its range and source.
ESTIMATES: tuple[Estimate, ...] = (
    # feed screw and nuts
    Estimate("screw_diameter_m", 8e-3, 10e-3, "M8..M10: both pass the ~11 mm bore of the ring stack"),
    Estimate("thread_lead_m", 1.0e-3, 1.5e-3, "ISO 261 pitches of M8..M10, fine to coarse"),
    Estimate("nut_outer_diameter_m", 16e-3, 24e-3, "1.6..2.4 nominal diameters, standard to flanged nuts"),
    Estimate("nut_length_m", 8e-3, 14e-3, "0.8..1.4 nominal diameters of engagement"),
    Estimate("screw_loss_factor", 0.2e-4, 3e-4, "structural loss factor of steel, ~1e-4 order"),
    # stack
    Estimate("stack_outer_diameter_m", 15.0e-3, 16.5e-3, "ring of 88..106 mm^2 at OD/ID 1.4 around an M10"),
    Estimate("stack_length_m", 25e-3, 35e-3, "29..41 um free stroke at ~1.2 um/mm (datasheet stacks: 1..1.5)"),
    Estimate("pzt_youngs_modulus_Pa", 25e9, 50e9, "effective Y33 of multilayer stacks; PZT-5A Y33^E = 53 GPa"),
    Estimate("stack_stroke_slope_per_Hz", 0.3e-3, 1.8e-3, "Fig. 6c not printed; the range the calibration "
             "could not tell apart"),
    Estimate("stack_preload_N", 150.0, 500.0, "5..15 % of the blocked force, usual stack preloads"),
    Estimate("preload_spring_stiffness_N_per_m", 0.5e6, 2e6, "tension springs kept soft against the stack"),
    Estimate("bond_layer_stiffness_N_per_m", 2.65e7, 4.4e7, "fit (3.54e7): +-25 %, its weak hold on the stall "
             "load (x 0.886 moved it 799 -> 795 N)"),
    Estimate("bond_layer_stiffening_per_m", 1e4, 4e4, "Fig. 6b's stiffening shape (not printed)"),
    Estimate("stack_cap_mass_kg", 3e-3, 8e-3, "steel end cap 2..5 mm thick over the ring"),
    Estimate("stack_damping_ratio", 0.02, 0.1, "PZT mechanical Q 5..25 in a stack with bond layers"),
    # housing
    Estimate("tube_wall_m", 1.0e-3, 2.2e-3, "thin-walled tube; 2.2 mm is what the paper's +33 % for 2A12 needs"),
    Estimate("tube_length_beyond_stack_m", 90e-3, 90e-3, "held: with the casings it makes the paper's 210 mm"),
    Estimate("tube_youngs_modulus_Pa", 200e9, 210e9, "45 steel, handbook; the material is an estimate, which "
             "the tube_material factor varies as a category"),
    Estimate("casing_wall_m", 2e-3, 4e-3, "machined 2A12 casings"),
    Estimate("casing_length_m", 45e-3, 45e-3, "held: 2 x 45 + 120 mm = the paper's 210 mm"),
    Estimate("casing_youngs_modulus_Pa", 70e9, 74e9, "2A12 handbook values"),
    Estimate("support_section_length_m", 15e-3, 25e-3, "casing wall between a nut support and the stack"),
    Estimate("housing_damping_ratio", 0.01, 0.05, "screwed joints, 1..5 % of critical"),
    # nut supports
    Estimate("nut_support_thickness_m", 2e-3, 4e-3, "steel annular plate"),
    Estimate("nut_support_outer_radius_m", 18e-3, 22e-3, "inside the 49 mm housing"),
    # motors and couplers
    Estimate("stator_diameter_mm", 40.0, 45.0, "fits the 49 mm outer diameter inside the casing walls"),
    Estimate("husm_stall_torque_Nm", 0.07, 0.2, "catalogue hollow USMs carried to 42 mm (design.py)"),
    Estimate("husm_rated_torque_Nm", 0.5, 0.7, "fraction of the stall torque: Shinsei USR60 rates half its "
             "maximum", relative_to="husm_stall_torque_Nm"),
    Estimate("husm_free_speed_rpm", 97.0, 138.0, "fit (114.6 r/min): -15..+20 %; speed follows n_f, "
             "so about 1.9..2.6 mm/s at 500 N, inside its 1.6..2.9 band"),
    Estimate("husm_rated_speed_rpm", 0.65, 0.85, "fraction of the free speed: a USM curve bends above the line",
             relative_to="husm_free_speed_rpm"),
    Estimate("husm_rotor_inertia_coefficient", 0.15, 0.35, "rotor ring share of the motor mass"),
    Estimate("coupler_wire_diameter_m", 0.8e-3, 1.2e-3, "music wire for a ~0.1 N m torsion spring"),
    Estimate("coupler_coil_diameter_m", 12e-3, 18e-3, "coil bore clears the 10 mm screw, coil the casing"),
    Estimate("coupler_turns", 3.0, 6.0, "active coils of a short torsion spring"),
    Estimate("coupler_damping_ratio", 0.02, 0.1, "spring with hooked ends"),
    Estimate("coupler_stop_angle_rad", 1.5, 1.5, "held: the stop is off in the paper's model (its stiffness "
             "ratio 0); the angle is the option's, not printed"),
    # contacts and friction
    Estimate("roughness_sigma_m", 0.1e-6, 0.2e-6, "finely ground threads, rms"),
    Estimate("asperity_radius_m", 10e-6, 40e-6, "ground steel (Nuri & Halling 1975 order)"),
    Estimate("asperity_density_per_m2", 1.0e10, 1.7e10, "eta R sigma 0.03..0.05 (Greenwood-Williamson 1966)"),
    Estimate("contact_adjustment", 0.3, 3.0, "the paper's k_a, not printed: a factor of 3 either way"),
    Estimate("face_contact_stiffness_N_per_m", 1e9, 4e9, "rigidised cap-nut and nut-support faces"),
    Estimate("contact_damping_ratio", 0.05, 0.2, "contact damping of faces and flanks"),
    Estimate("thread_friction", 0.10, 0.15, "lubricated steel on steel (VDI 2230 class B: 0.08..0.16)"),
    Estimate("face_friction", 0.10, 0.20, "dry to lubricated steel faces"),
    Estimate("static_to_coulomb_ratio", 1.2, 1.5, "Canudas de Wit 1995: 1.5"),
    Estimate("presliding_m", 1e-6, 5e-6, "presliding of a loaded steel contact, micrometres"),
    Estimate("bristle_damping_s_per_m", 0.5, 2.0, "bristle mode damping ~0.2..0.8 at 1 kN"),
    Estimate("spline_friction_N", 1.0, 4.0, "two miniature ball splines, 0.5..2 N drag each"),
    Estimate("spline_friction_speed_m_per_s", 0.5e-3, 2e-3, "regularisation of the spline drag"),
    Estimate("ball_spline_mass_kg", 0.02, 0.04, "miniature ball-spline nuts"),
    Estimate("misc_mass_kg", 0.0, 0.0, "not drawn: closes each drawn model on the measured 0.82 kg"),
    # where the loop's compliance sits: the alternatives to the fitted bond layers (place_compliance)
    Estimate("nut_support_roark_coefficient", 0.2, 0.72, "the support plate's rim from clamped (Roark's 0.2, "
             "the prototype's) to simply supported: 3.61x the clamped plate's compliance at b/a = 0.275, "
             "nu = 0.27 (the axisymmetric plate equation; Roark, Formulas for Stress and Strain, Table 11.2, "
             "cases 1a and 1b)", placement=True),
    Estimate("housing_joint_compliance_m_per_N", 0.0, 28.2e-9, "the supports seated in screwed casings (paper "
             "section 3.4): up to the whole of the bond layers' fitted 1/k_i0 = 28.2 nm/N, which a datasheet "
             "ring stack does not have (stack.py)", placement=True),
    Estimate("stack_base_compliance_m_per_N", 0.0, 28.2e-9, "the stack seated on its support (an insulating "
             "disc or a bond; the paper rigidised the faces and reconciled its model by k_a, section 3.3): up to "
             "the whole of the bond layers' fitted 28.2 nm/N", placement=True),
)

#: What a drawn model must reproduce to count: its prototype's peak speed at 500 N inside the accepted
#: band of the measured 2.2 mm/s (jaxworm.studies.design.targets). The estimates are drawn without refitting, so
#: many draws describe an actuator that is not the one measured (a finer thread and a stiffer
#: motor curve at once, say); conditioning on the measurement -- rejection sampling on the one
#: measured speed every draw can be compared with -- keeps those that are. The bands over every draw
#: are reported beside (``bands_all.csv``).
CONDITION = (500.0, 1.6, 2.9)  # load (N), lowest and highest speed (mm/s)
#: The prototype's measured points a drawn model is weighed by, each a target of
#: :data:`jaxworm.studies.design.targets.TARGETS` (centre and accepted band): the likelihood of a model is the
#: product over them of a normal density of the model's own value, centred on the measured value with
#: the band as its 95 % interval (sigma = band width / 4). The hard cut (:data:`CONDITION`) keeps the
#: first alone, inside its band.
MEASURED_POINTS = {"speed_500N_mm_s": "peak speed at 500 N (mm/s)", "rated_load_N": "load of peak power (N)",
                   "stall_load_N": "stall load (N)"}
#: Loads (N) of the prototype's speed-load curve in a drawn model from which the measured points are
#: read when a study has no curve of its own (jaxworm.studies.analyses.robust): the rated load from the peak
#: of power, the stall load where the speed falls to the stall speed.
CONDITION_LOADS_N = (300.0, 400.0, 500.0, 600.0, 700.0, 800.0, 900.0, 1000.0)
#: The ways a study's results are taken over the drawn models: every model alike, the hard cut, the
#: likelihood weights.
CONDITIONINGS = ("none", "hard_cut", "likelihood")
#: Loads (N) of the speed-load band.
BAND_LOADS_N = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)
#: Loads (N) of the paper's section-5 study.
STUDY_LOADS_N = (300.0, 500.0, 700.0)
#: Fewest drawn models the command runs: the 5-95 % bands need at least 20 models to have one beyond
#: each 5 % point, and the draws number a power of two (Sobol' balance), so 32.
MIN_SAMPLES = 32
BAND_COLUMNS = ("load_N", "speed_p5_mm_s", "speed_p50_mm_s", "speed_p95_mm_s", "power_density_p5_W_per_kg",
                "power_density_p50_W_per_kg", "power_density_p95_W_per_kg")
FINDING_COLUMNS = ("figure", "finding", "fraction_holding", "fraction_holding_weighted")


def drawn_ranges() -> list[Estimate]:
    """The estimates that are drawn (``low < high``), in table order, the compliance placements aside."""
    return [e for e in ESTIMATES if e.high > e.low and not e.placement]


def placement_ranges() -> list[Estimate]:
    """The alternative places of the loop's compliance (:func:`place_compliance`), in table order."""
    return [e for e in ESTIMATES if e.placement]


def close_on_measured(d: Design) -> Design:
    """``d`` with its stack at the paper's blocked force, its motor its own, its mass the measured one."""
    area = float(stack.ring_area_m2(d.stack_outer_diameter_m, d.stack_diameter_ratio))
    d = d.replace(stack_blocked_stress_Pa=BLOCKED_FORCE_N / area,
                  husm_reference_stator_diameter_mm=d.stator_diameter_mm, misc_mass_kg=0.0)
    parts = float(geometry.total_mass_kg(d))
    return d.replace(misc_mass_kg=max(PROTOTYPE_MASS_KG - parts, 0.0))


def draw(n: int, *, seed: int = 0, base: Design | None = None, placements: bool = False) -> list[Design]:
    """``n`` (a power of two) models with every estimate drawn jointly, log-uniform in its range; with
    ``placements`` the loop's compliance is also placed anew in each (:func:`place_compliance`)."""
    return draw_with_units(n, seed=seed, base=base, placements=placements)[0]


#: Where the scrambling seed of the placements' own Sobol' sequence starts from (the estimates' seed plus
#: this): the other parameters are drawn alike with and without the placements.
PLACEMENT_SEED_OFFSET = 1
#: The share of the bond layers' drawn compliance they keep at least: the paper measured the stack
#: itself off its Eq. 1 (Fig. 6a), so some of the compliance is the stack's own.
BOND_FLOOR = 0.1
#: The places the bond layers' compliance is shared among, in the order of :func:`placement_shares`.
PLACES = ("bond_layers", "support_plate", "housing_joints", "stack_base")


def draw_with_units(n: int, *, seed: int = 0, base: Design | None = None, placements: bool = False):
    """:func:`draw`'s models, the unit-cube points behind them (n, d) and their names: each drawn
    estimate's field, then, with ``placements``, the share of the bond layers' compliance at each of
    :data:`PLACES` (:func:`placement_shares`)."""
    from jaxworm.physics.prototype import PROTOTYPE

    base = PROTOTYPE if base is None else base
    ranges = drawn_ranges()
    u = sample("sobol", n, unit_box(len(ranges)), seed)
    names = [e.field for e in ranges]
    shares = None
    if placements:
        shares = placement_shares(sample("sobol", n, unit_box(len(PLACES) - 1), seed + PLACEMENT_SEED_OFFSET))
        names += [f"share_{p}" for p in PLACES]
    out = []
    for i, row in enumerate(u):
        values = {}
        for e, ui in zip(ranges, row):
            values[e.field] = e.low * (e.high / e.low) ** ui
        for e in ranges:
            if e.relative_to is not None:
                values[e.field] *= values[e.relative_to]
        d = base.replace(**values)
        if shares is not None:
            placed = place_compliance(d, shares[i])
            shares[i] = placed_shares(d, placed)  # as placed: an alternative at its range's top keeps less
            d = placed
        out.append(close_on_measured(d))
    units = u if shares is None else np.concatenate([u, shares], axis=1)
    return out, units, names


def placed_shares(before: Design, after: Design) -> np.ndarray:
    """The shares of ``before``'s bond-layer compliance that :func:`place_compliance` put at each of
    :data:`PLACES` in ``after``."""
    c = bond_layer_compliance(before)
    return np.array([bond_layer_compliance(after) / c,
                     (support_plate_compliance(after) - support_plate_compliance(before)) / c,
                     float(after.housing_joint_compliance_m_per_N - before.housing_joint_compliance_m_per_N) / c,
                     float(after.stack_base_compliance_m_per_N - before.stack_base_compliance_m_per_N) / c])


def placement_shares(u) -> np.ndarray:
    """Shares (n, 4) of the bond layers' compliance at each of :data:`PLACES` from unit points (n, 3).

    The spacings of the sorted points are uniform on the simplex (every way of sharing the compliance
    among the four places alike); the bond layers keep at least :data:`BOND_FLOOR`.
    """
    u = np.atleast_2d(np.asarray(u, float))
    edges = np.sort(np.concatenate([np.zeros((u.shape[0], 1)), u, np.ones((u.shape[0], 1))], axis=1), axis=1)
    spacing = np.diff(edges, axis=1) * (1.0 - BOND_FLOOR)
    spacing[:, 0] += BOND_FLOOR
    return spacing


def support_plate_compliance(d: Design) -> float:
    """The nut support plate's compliance (m/N) (:func:`jaxworm.physics.housing.plate_stiffness`)."""
    from jaxworm.physics import housing

    return 1.0 / float(housing.plate_stiffness(d.nut_support_youngs_modulus_Pa, d.nut_support_poisson_ratio,
                                               d.nut_support_thickness_m, d.nut_support_outer_radius_m,
                                               d.nut_support_roark_coefficient))


def bond_layer_compliance(d: Design) -> float:
    """The bond layers' compliance (m/N) at the stack's preload, as its stack polynomial holds it."""
    return 1.0 / float(d.bond_layer_stiffness_N_per_m + d.bond_layer_stiffening_per_m * d.stack_preload_N)


def place_compliance(d: Design, shares) -> Design:
    """``d`` with its bond layers' compliance shared among :data:`PLACES` as ``shares`` (4, summing to 1).

    The stall fit fixes how much compliance the loop has beyond its modelled parts, not where it sits
    (results/physics.md): the bond layers keep ``shares[0]`` of theirs (k_i0 and its stiffening both
    raised by 1 / share, so they keep their shape), the support plate takes ``shares[1]`` (its rim
    moves from clamped towards simply supported: the Roark coefficient, capped at its range's top, the
    rest staying in the bond layers), the supports' seats in the casing ``shares[2]`` and the stack's
    base ``shares[3]``; each alternative at most its range's top (:data:`ESTIMATES`), the rest staying
    in the bond layers. At the stack's preload and no load the loop's compliance is the same; under
    load the moved share no longer stiffens as the bond layers do.
    """
    share = np.asarray(shares, float)
    if share.shape != (len(PLACES),) or np.any(share < 0) or not abs(share.sum() - 1.0) < 1e-9:
        raise ValueError(f"shares must be {len(PLACES)} numbers >= 0 summing to 1, got {share.tolist()}")
    by = {e.field: e for e in placement_ranges()}
    c_bond = bond_layer_compliance(d)
    c_plate = support_plate_compliance(d)
    roark = float(d.nut_support_roark_coefficient)
    plate = min(share[1] * c_bond, c_plate * (by["nut_support_roark_coefficient"].high / roark - 1.0))
    joint = min(share[2] * c_bond, by["housing_joint_compliance_m_per_N"].high)
    base = min(share[3] * c_bond, by["stack_base_compliance_m_per_N"].high)
    kept = 1.0 - (plate + joint + base) / c_bond
    return d.replace(bond_layer_stiffness_N_per_m=float(d.bond_layer_stiffness_N_per_m) / kept,
                     bond_layer_stiffening_per_m=float(d.bond_layer_stiffening_per_m) / kept,
                     nut_support_roark_coefficient=roark * (1.0 + plate / c_plate),
                     housing_joint_compliance_m_per_N=float(d.housing_joint_compliance_m_per_N) + joint,
                     stack_base_compliance_m_per_N=float(d.stack_base_compliance_m_per_N) + base)


# --- the paper's section-5 findings ------------------------------------------------------------------

#: pd[(factor_value, load_N)] -> power density (W/kg) of one drawn model in one one-factor sweep.
Check = Callable[[dict], bool]


@dataclasses.dataclass(frozen=True)
class Finding:
    """One finding of the paper's section 5, as a check over a small one-factor sweep of a model."""

    figure: str
    finding: str
    factor: str
    values: tuple  # factor values the check reads besides the baseline 1.0 (or the prototype's material)
    check: Check


def _rises(pd, lo, hi, load):
    return pd[(hi, load)] > pd[(lo, load)]


FINDINGS: tuple[Finding, ...] = (
    Finding("11", "a larger coupler wire raises power density at 500 N (rise, then saturation)",
            "coupler_wire_diameter", (0.8, 1.4),
            lambda pd: _rises(pd, 0.8, 1.0, 500.0) and _rises(pd, 0.8, 1.4, 500.0)),
    Finding("12a", "power density falls with housing thickness at 300 and 500 N", "housing_thickness", (0.7, 1.5),
            lambda pd: all(pd[(0.7, f)] > pd[(1.0, f)] > pd[(1.5, f)] for f in (300.0, 500.0))),
    Finding("12b", "a thicker nut support (1.2x) raises power density at 500 and 700 N", "nut_support_thickness",
            (1.2,), lambda pd: all(_rises(pd, 1.0, 1.2, f) for f in (500.0, 700.0))),
    Finding("12c", "a 2A12 tube raises the 500 N power density by 23..43 % (paper: 33 %)", "tube_material",
            ("2A12",), lambda pd: 1.23 <= pd[("2A12", 500.0)] / pd[(fct.DEFAULT_MATERIAL, 500.0)] <= 1.43),
    Finding("13a", "at 500 N the power density has an optimum above the original nut diameter (about 1.2x)",
            "nut_diameter", (1.2, 1.4), lambda pd: pd[(1.2, 500.0)] > max(pd[(1.0, 500.0)], pd[(1.4, 500.0)])),
    Finding("13b", "a larger thread lead (1.4x) does not raise power density at 500 and 700 N", "thread_lead",
            (1.4,), lambda pd: all(pd[(1.4, f)] <= pd[(1.0, f)] for f in (500.0, 700.0))),
    Finding("14a", "a larger stack diameter (1.1x) raises power density at 500 and 700 N", "stack_diameter",
            (1.1,), lambda pd: all(_rises(pd, 1.0, 1.1, f) for f in (500.0, 700.0))),
    Finding("14b", "a longer stack (1.3x) raises power density at every load", "stack_length", (1.3,),
            lambda pd: all(_rises(pd, 1.0, 1.3, f) for f in STUDY_LOADS_N)),
    Finding("15", "a smaller stator (0.75x) raises power density at 500 N; a larger one (1.3x) at 700 N",
            "stator_diameter", (0.75, 1.3), lambda pd: _rises(pd, 1.0, 0.75, 500.0) and _rises(pd, 1.0, 1.3, 700.0)),
)


def _baseline_value(factor: str):
    return fct.DEFAULT_MATERIAL if factor == "tube_material" else 1.0


def sweep_cases(findings: Sequence[Finding] = FINDINGS) -> list[tuple[str, object]]:
    """Every (factor, value) the findings read, the baseline (``None``, 1.0) first, each once."""
    cases: list[tuple[str, object]] = [(None, 1.0)]
    for f in findings:
        for v in f.values:
            if (f.factor, v) not in cases:
                cases.append((f.factor, v))
    return cases


def _case_design(model: Design, factor, value) -> Design:
    if factor is None:
        return model
    if factor == "tube_material":
        return fct.apply_factors(model, material=str(value))
    return fct.apply_factors(model, {factor: float(value)})


def evaluate_finding(finding: Finding, pd_of_case: dict) -> float:
    """1.0 if ``finding`` holds for one model, 0.0 if not, NaN if a run it needs was unusable.

    ``pd_of_case[(factor, value, load)]`` holds the model's power densities (NaN where unusable);
    the baseline is stored under factor ``None``.
    """
    pd = {}
    for v in (_baseline_value(finding.factor),) + tuple(finding.values):
        for load in STUDY_LOADS_N:
            key = (None, 1.0, load) if v == _baseline_value(finding.factor) else (finding.factor, v, load)
            pd[(v, load)] = pd_of_case.get(key, np.nan)
    if not all(np.isfinite(x) for x in pd.values()):
        return np.nan
    return 1.0 if finding.check(pd) else 0.0


@dataclasses.dataclass(frozen=True)
class UncertaintyResult:
    """What :func:`study` found: the bands, the findings' robustness and every run behind them."""

    bands: list[dict]  # one row per load, keys BAND_COLUMNS, over the models consistent with the measurements
    findings: list[dict]  # one row per finding, keys FINDING_COLUMNS plus "models" (evaluable count)
    runs: list[dict]  # every run: model, factor, value, load_N, speed_mm_s, power_density_W_per_kg, status
    n_models: int
    consistent: list[int]  # the models whose own prototype meets CONDITION
    bands_all: list[dict]  # the bands over every drawn model, consistent or not
    info: dict = dataclasses.field(default_factory=dict)  # what the runs took (sweeps.sweep.run_designs)
    models: tuple = ()  # the drawn models (Designs), in the order of the "model" index of the runs
    weights: tuple = ()  # each model's likelihood weight (likelihood_weights; summing to 1)
    points: tuple = ()  # each model's measured points (curve_points)
    bands_weighted: list = dataclasses.field(default_factory=list)  # the bands under the likelihood weights
    placements: bool = False  # whether the loop's compliance was placed anew in each model

    @property
    def effective_sample_size(self) -> float:
        """Kish's effective sample size of the likelihood weights."""
        return effective_sample_size(self.weights)


def _default_config():
    """The study's runs when no config is given: the sweeps' settling and a window of 4 periods."""
    from jaxworm.engine.plans import RunConfig

    return RunConfig(settle_s=0.4, n_measure=4)


def study(n_samples: int, *, seed: int = 0, config=None, grid_Hz=GRID_HZ, refine_points: int = DEFAULT_REFINE_POINTS,
          band_loads_N=BAND_LOADS_N, findings: Sequence[Finding] = FINDINGS, base: Design | None = None,
          workers: int = 1, store: str | Path | None = None, keep_store: bool = False, executor=None,
          chunk_points: int = DEFAULT_CHUNK_POINTS, progress=None, stop_after: int | None = None,
          placements: bool = False) -> UncertaintyResult:
    """Draw ``n_samples`` models, run their speed-load curves and finding sweeps, summarise.

    With ``placements`` each model's loop compliance is also placed anew (:func:`place_compliance`).
    The bands and findings are taken over the models that meet :data:`CONDITION` (the hard cut), the
    bands also over every model and under the likelihood weights of each model's measured points
    (:data:`MEASURED_POINTS`, read from its own speed-load curve), the findings also weighted.

    Each factor case resizes its model with the growing envelope (:func:`jaxworm.physics.factors.apply_factors`).
    Every drawn model is run, whether or not it could be built (a drawn model is a hypothesis about the
    built prototype, not a candidate design); each run says whether its design is ``buildable`` and
    which limit binds (:mod:`jaxworm.physics.limits`).

    ``config`` is a :class:`~jaxworm.engine.plans.RunConfig` (default: the sweeps' settling and window);
    every run settles for ``config.settle_s`` (no settling rule). The runs go through
    :func:`jaxworm.studies.sweeps.sweep.run_designs` in chunks of ``chunk_points`` points and the sweeps'
    kernel calls: on ``executor`` / ``workers`` (:mod:`jaxworm.parallel.executors`), finished chunks
    kept in ``store`` (a folder; removed at the end unless ``keep_store``) for a rerun to resume;
    ``progress(done, total)`` is called as chunks finish and ``stop_after`` stops after that many
    (``KeyboardInterrupt``). Neither the chunks nor the workers change a number; the kernel calls hold
    :data:`~jaxworm.studies.sweeps.sweep.DEFAULT_BATCH` runs on a CPU (a GPU worker's are larger, which may
    change the last bits, as any other batch size may).
    """
    from ..sweeps.sweep import DEFAULT_BATCH, run_designs

    config = _default_config() if config is None else config
    models = draw(n_samples, seed=seed, base=base, placements=placements)
    cases = sweep_cases(findings)
    band_loads = tuple(float(x) for x in band_loads_N)
    points = []  # (model index, factor, value, load)
    designs = []
    for i, m in enumerate(models):
        for factor, value in cases:
            d = _case_design(m, factor, value)
            loads = sorted(set(STUDY_LOADS_N) | (set(band_loads) if factor is None else set()))
            for load in loads:
                points.append((i, factor, value, load))
                designs.append(d)
    res = run_designs(designs, np.array([p[3] for p in points], float), "push", grid=np.asarray(grid_Hz, float),
                      refine_points=refine_points, config=config, settling=None, chunk_points=chunk_points,
                      batch=DEFAULT_BATCH, workers=workers, store=store, keep_store=keep_store, progress=progress,
                      stop_after=stop_after, executor=executor)
    infeasible = res["status"] == STATUS["infeasible"]  # not simulated
    usable = usable_status(res["status"]) & np.isfinite(res["speed_m_per_s"])
    runs = []
    for k, (i, factor, value, load) in enumerate(points):
        ok = bool(usable[k])
        speed = float(res["speed_m_per_s"][k]) if ok else np.nan
        pd = float(res["power_density_W_per_kg"][k]) if ok else np.nan
        status = -1 if infeasible[k] else int(res["status"][k])
        runs.append({"model": i, "factor": "" if factor is None else factor, "value": value, "load_N": load,
                     "speed_mm_s": 1e3 * speed, "power_density_W_per_kg": pd, "status": status,
                     "buildable": bool(res["buildable"][k]), "binding_limit": str(res["binding_limit"][k])})
    keep = consistent_models(runs)
    kept = [r for r in runs if r["model"] in keep]
    measured = model_points(runs, len(models))
    weights = likelihood_weights(measured)
    found = findings_from_runs(kept, findings)
    for row, w_row in zip(found, findings_from_runs(runs, findings, weights)):
        row["fraction_holding_weighted"] = w_row["fraction_holding"]
    return UncertaintyResult(bands=bands_from_runs(kept, band_loads), findings=found,
                             runs=runs, n_models=len(models), consistent=keep,
                             bands_all=bands_from_runs(runs, band_loads), info=res["info"], models=tuple(models),
                             weights=tuple(float(w) for w in weights), points=tuple(measured),
                             bands_weighted=bands_from_runs(runs, band_loads, weights), placements=placements)


def study_budget(n_samples: int, *, config=None, grid_Hz=GRID_HZ, refine_points: int = DEFAULT_REFINE_POINTS,
                 band_loads_N=BAND_LOADS_N, findings: Sequence[Finding] = FINDINGS):
    """What :func:`study` will cost (a :class:`jaxworm.studies.sweeps.budget.Budget`): its cases' peak searches
    on the prototype (:func:`jaxworm.studies.sweeps.budget.sweep_budget`, at each case's own step), once per drawn
    model. Raises :class:`~jaxworm.engine.timestep.OutsideValidity` for a grid outside the model's range."""
    from jaxworm.physics.prototype import PROTOTYPE

    from ..sweeps import budget as bd
    from ..sweeps.sweep import Case, one_factor_cases

    config = _default_config() if config is None else config
    timestep.valid_time_step(PROTOTYPE, "push", grid_Hz, config.dt_s)
    band_loads = {float(x) for x in band_loads_N}
    parts = []
    for factor, value in sweep_cases(findings):
        case = Case.of() if factor is None else one_factor_cases(factor, [value])[0]
        loads = sorted(set(STUDY_LOADS_N) | (band_loads if factor is None else set()))
        parts.append(bd.sweep_budget("uncertainty", [case], loads, "push", grid_Hz, refine_points, config, None))
    return bd.scaled(bd.combine("uncertainty", *parts), n_samples)


def curve_points(loads_N, speeds_mm_s) -> dict:
    """The measured points (:data:`MEASURED_POINTS`, by their column names) of one model's speed-load
    curve of its prototype, and the curve's top load (``curve_top_load_N``).

    Loads without a usable speed (NaN) are left out. The speed at 500 N is the curve's there (NaN if
    it has none); the rated load the peak of power (:func:`jaxworm.studies.design.performance.peak_power`); the
    stall load where the speed falls to the stall speed (:func:`~jaxworm.studies.design.performance.stall_load`),
    ``inf`` where it still moves at the curve's last load (what the likelihood then takes is the chance
    of a stall above that load) and NaN without a usable speed at all.
    """
    from ..design.performance import STALL_SPEED_M_PER_S, peak_power, stall_load

    loads = np.asarray(loads_N, float)
    speeds = np.asarray(speeds_mm_s, float)
    keep = np.isfinite(speeds)
    loads, speeds = loads[keep], speeds[keep]
    at = np.flatnonzero(loads == CONDITION[0])
    out = {"speed_500N_mm_s": float(speeds[at[0]]) if at.size else np.nan,
           "rated_load_N": peak_power(loads, 1e-3 * speeds)[0] if loads.size else np.nan,
           "stall_load_N": np.nan, "curve_top_load_N": float(loads.max()) if loads.size else np.nan}
    if loads.size:
        stall = stall_load(loads, 1e-3 * speeds)
        moving = speeds[np.argmax(loads)] > 1e3 * STALL_SPEED_M_PER_S
        out["stall_load_N"] = np.inf if (np.isnan(stall) and moving) else stall
    return out


def log_likelihood(points: dict) -> float:
    """The log-likelihood of one model's measured points (:func:`curve_points`; see :data:`MEASURED_POINTS`):
    -inf where a point is missing; a stall load above the curve's top load counts the chance of a
    stall anywhere above it."""
    from math import erfc, log, sqrt

    from ..design.targets import TARGETS

    total = 0.0
    for name, target in MEASURED_POINTS.items():
        lo, hi, centre = TARGETS[target]
        sigma = (hi - lo) / 4.0
        y = points.get(name, np.nan)
        if y == np.inf:
            tail = 0.5 * erfc((points["curve_top_load_N"] - centre) / (sigma * sqrt(2.0)))
            total += log(tail) if tail > 0 else -np.inf
        elif not np.isfinite(y):
            return -np.inf
        else:
            total += -0.5 * ((y - centre) / sigma) ** 2
    return float(total)


def likelihood_weights(points: Sequence[dict]) -> np.ndarray:
    """Normalised likelihood weights (summing to 1) of models from their measured points; all zero when
    no model has a finite likelihood."""
    logl = np.array([log_likelihood(p) for p in points], float)
    if not np.any(np.isfinite(logl)):
        return np.zeros(logl.size)
    w = np.exp(logl - np.max(logl[np.isfinite(logl)]))
    return w / w.sum()


def hard_cut(points: Sequence[dict]) -> np.ndarray:
    """1.0 for the models whose prototype's speed at 500 N meets :data:`CONDITION`, else 0.0."""
    _, lo, hi = CONDITION
    v = np.array([p.get("speed_500N_mm_s", np.nan) for p in points], float)
    return ((v >= lo) & (v <= hi)).astype(float)


def conditioning_weights(points: Sequence[dict], how: str) -> np.ndarray:
    """Weights (summing to 1, or all zero) of the models under one of :data:`CONDITIONINGS`."""
    if how == "none":
        w = np.ones(len(points))
    elif how == "hard_cut":
        w = hard_cut(points)
    elif how == "likelihood":
        return likelihood_weights(points)
    else:
        raise ValueError(f"unknown conditioning {how!r}; use one of {', '.join(CONDITIONINGS)}")
    return w / w.sum() if w.sum() > 0 else w


def effective_sample_size(weights) -> float:
    """Kish's effective sample size (sum w)^2 / sum w^2 of a weighted ensemble (0 without weight)."""
    w = np.asarray(weights, float)
    return float(w.sum() ** 2 / np.sum(w**2)) if np.sum(w**2) > 0 else 0.0


def weighted_percentiles(values, weights, q) -> np.ndarray:
    """Percentiles ``q`` (0..100) of ``values`` under ``weights``: the inverse of the weighted empirical
    distribution, the smallest value with at least q % of the weight at or below it (equal weights:
    numpy's "inverted_cdf"), so that a model of negligible weight moves no percentile; NaN values and
    zero weights are left out (NaN when none is left)."""
    v = np.asarray(values, float)
    w = np.broadcast_to(np.asarray(weights, float), v.shape)
    keep = np.isfinite(v) & (w > 0)
    q = np.atleast_1d(np.asarray(q, float)) / 100.0
    if not keep.any():
        return np.full(q.shape, np.nan)
    v, w = v[keep], w[keep]
    order = np.argsort(v, kind="stable")
    v, w = v[order], w[order]
    cdf = np.cumsum(w) / w.sum()
    idx = np.searchsorted(cdf, q * (1.0 - 1e-12), side="left")
    return v[np.minimum(idx, v.size - 1)]


def consistent_models(runs: Sequence[dict]) -> list[int]:
    """The models whose own prototype (baseline runs) meets :data:`CONDITION`."""
    load, lo, hi = CONDITION
    return sorted(r["model"] for r in runs
                  if r["factor"] == "" and r["load_N"] == load and lo <= r["speed_mm_s"] <= hi)


def bands_from_runs(runs: Sequence[dict], band_loads=BAND_LOADS_N,
                    weights: Sequence[float] | None = None) -> list[dict]:
    """5th, 50th and 95th percentiles over the models of speed and power density at each load; with
    ``weights`` (one per model index) the weighted percentiles (:func:`weighted_percentiles`)."""
    rows = []
    for load in band_loads:
        sel = [r for r in runs if r["factor"] == "" and r["load_N"] == load]
        v = np.array([r["speed_mm_s"] for r in sel], float)
        p = np.array([r["power_density_W_per_kg"] for r in sel], float)
        if weights is not None:
            w = np.array([weights[r["model"]] for r in sel], float)
            pv, pp = weighted_percentiles(v, w, (5, 50, 95)), weighted_percentiles(p, w, (5, 50, 95))
        else:
            v, p = v[np.isfinite(v)], p[np.isfinite(p)]
            pv = np.percentile(v, (5, 50, 95)) if v.size else (np.nan,) * 3
            pp = np.percentile(p, (5, 50, 95)) if p.size else (np.nan,) * 3
        rows.append(dict(zip(BAND_COLUMNS, (load, *map(float, pv), *map(float, pp)))))
    return rows


def model_points(runs: Sequence[dict], n_models: int) -> list[dict]:
    """Each model's measured points (:func:`curve_points`) from its prototype's runs in ``runs``."""
    curves: list[dict] = [{} for _ in range(n_models)]
    for r in runs:
        if r["factor"] == "":
            curves[r["model"]][r["load_N"]] = r["speed_mm_s"]
    return [curve_points(list(c), list(c.values())) for c in curves]


def findings_from_runs(runs: Sequence[dict], findings: Sequence[Finding] = FINDINGS,
                       weights: Sequence[float] | None = None) -> list[dict]:
    """For each finding, the fraction of the models (where it can be evaluated) in which it holds;
    with ``weights`` (one per model index) the weighted fraction."""
    per_model: dict[int, dict] = {}
    for r in runs:
        key = (None if r["factor"] == "" else r["factor"], r["value"] if r["factor"] else 1.0, r["load_N"])
        per_model.setdefault(r["model"], {})[key] = r["power_density_W_per_kg"]
    rows = []
    for f in findings:
        held = np.array([evaluate_finding(f, pd) for pd in per_model.values()], float)
        w = np.ones(held.size) if weights is None else np.array([weights[i] for i in per_model], float)
        keep = np.isfinite(held) & (w > 0)
        fraction = float(np.sum(held[keep] * w[keep]) / np.sum(w[keep])) if keep.any() else np.nan
        rows.append({"figure": f.figure, "finding": f.finding, "fraction_holding": fraction,
                     "models": int(np.sum(np.isfinite(held)))})
    return rows


def band_contains(bands: Sequence[dict], load_N: float, power_density_W_per_kg: float) -> bool:
    """Whether the 5..95 % power-density band at ``load_N`` contains a value (e.g. the measured 1.34 W/kg)."""
    row = next(r for r in bands if r["load_N"] == load_N)
    return row["power_density_p5_W_per_kg"] <= power_density_W_per_kg <= row["power_density_p95_W_per_kg"]
