"""3D-printed helical flexible joint with presetable stiffness (MODELS.md §H).

Paper: *Design of 3D-Printed Flexible Joints With Presetable Stiffness for Surgical Robots*
(``shared/papers/000_d1c1a3871eced94d.txt``).

A spring-like helix of rectangular section (radial width ``a``, axial thickness ``b``) printed
in one of eight metals (Table 2); four cables run through holes on the mean coil diameter ``D``
and bend it in two directions. The stiffness is "preset" by the choice of material. The
joint's base frame has z along the unloaded joint axis and x, y through the +x and +y cable
holes; its tip starts at ``(0, 0, l_0)``.

Closed form, batched over leading axes (inputs broadcast like numpy):

* :func:`bending_angle` — eq. (18), θ (rad) from the cable forces;
* :func:`axial_compression` — eq. (19), y (mm);
* :func:`bending_plane` — eq. (20), β (rad);
* :func:`bending_radius` — eq. (12), r = (l_0 − y)/θ (mm; ``inf`` when θ = 0);
* :func:`tip_pose` — 4×4 constant-curvature tip frame (:func:`arc_transform`, safe at θ → 0);
* :func:`joint_configuration` — all of the above (and the stress, cable displacements) in one pass;
* the simulator's step, batched over envs: :class:`JointCoefficients` (the params' derived
  constants, evaluated once per params, arrays over a batch of stacked params) and
  :func:`joint_statics` (tip position and axis, θ, compression, yield ratio and the pulled
  cables' displacements, without building 4×4 frames); the series' :class:`SeriesCoefficients`
  and :func:`series_statics`;
* :func:`max_stress`, :func:`yield_ratio`, :func:`is_elastic`, :func:`max_elastic_force` —
  the elastic limit;
* :func:`cable_displacements` (model: force → cable path shortening, with compression) and the
  paper's pure displacement kinematics :func:`bending_angle_from_cable` (eq. 1) and
  :func:`bending_radius_from_cable` (eq. 2); :func:`forces_from_cable_pulls` inverts the model
  (force ← commanded pulls, closed form, slack cables handled);
* :func:`max_bending_angle` — eq. (3);
* :func:`friction_ratio` (cable friction) and :func:`loaded_statics` (external tip load);
* :func:`bending_strain_energy`, :func:`axial_strain_energy` — eqs. (4)–(8) and (13), whose
  derivatives give (18) and (19) (Castigliano; the tests check it by finite differences);
* the two-joint series of Fig. 16: :class:`HelicalSeriesParams`,
  :func:`series_configuration`, :func:`series_tip_pose`, :func:`series_cable_displacements`,
  :func:`series_forces_from_cable_pulls`;
* model inversion for the baselines: :func:`direction_forces` (closed form),
  :func:`solve_tip_position` and :func:`series_solve_tip` (least squares, warm-started, with
  the residual and a convergence flag in an :class:`InverseResult`).

Cable-force convention (paper §II-D): only one cable of each opposite pair pulls. ``fx > 0``
is the tension (N) of the cable at +x, ``fx < 0`` that of the cable at −x, the same for ``fy``.
The bending moment is M = D·F_xy/2 with F_xy = √(fx² + fy²) (16), the axial load
F = |fx| + |fy| (17), and the joint bends towards the pulled cables, in the plane at
β = atan2(fy, fx) (20).

Assumptions (the paper is silent; MODELS.md defaults unless stated):

* section thickness ``b`` = 0.8 mm (MODELS.md; gives θ ≈ 71.5° for 18Ni300 at 38.7 N, the
  paper's FEA load case of Fig. 5);
* eq. (9) for the torsion constant K is used **as printed**, ``(a b³/8)[16/3 − 3.36 (b/a)
  (1 − b⁴/(12 a⁴))]`` with full side lengths ``a``, ``b``. Roark's form with full sides has
  ``/16`` in place of ``/8`` (the paper's K is twice it); λ_θ and λ_y of Table 3 were fitted by
  FEA against the printed model, so the printed form is the one they correct;
* peak stress: the paper gives no stress formula; it stops its linear-elastic FEA when the peak
  von Mises stress (at the threading holes) reaches the yield strength. We take the nominal
  bending stress of the coil wire, σ_nom = M (b/2)/I with M = D F_xy/2 (MODELS.md), times a
  stress-concentration factor ``stress_concentration`` = 3.53, calibrated on the paper's one
  stated yield point (AlSi10Mg reaches its 270 MPa at 10 N). The same factor puts the yield of
  18Ni300 (1050 MPa) at 38.9 N, within 0.5 % of the FEA load case of Fig. 5 (38.7 N) — two
  independent points that agree, which is why a single geometric factor is used. Set it to 1
  for the plain formula of MODELS.md;
* the material's yield strength is Table 2's mean (the ± spread is kept in :data:`MATERIALS`);
* series (Fig. 16): the distal joint's cables pass through the proximal joint at its mean
  diameter, at holes rotated by ``cable_offset`` = π/4 from the proximal joint's own (eight
  holes, evenly spaced), and the distal joint is mounted rotated by the same angle so its
  cables run straight; a rigid spacer of length ``spacer_length`` = 0 mm joins the joints.

Beyond the paper's model (issue 13; both off by default, which is the paper's model bit for bit):

* **cable friction** ``cable_mu`` = μ (default 0, the paper's assumption 1 of smooth cables): a
  capstan over each cable's wrap. The tensions fall as T(s) = T_b e^{−μφ(s)} along the joint, φ
  the bend accumulated from the base (every cable turns with the joint), and the local curvature
  follows the local moment, so θ = ln(1 + μθ₀)/μ with θ₀ the angle of eq. (18) for the base
  tensions (:func:`friction_ratio`); the compression falls by the same ratio, the curvature
  falls from base to tip (no longer constant: the tip is the closed form of
  :meth:`_Arc.with_friction`), the peak stress stays that of the base section. A pull still
  gives the frictionless bend (the shortenings scale with θ and y) at a larger motor tension.
  In the series the distal cables reach the distal joint with 1/(1 + μ₁θ₁₀) of their tension.
  Only the loading branch (tensions rising, friction against the motor) is modelled: releasing
  a cable reverses the friction (hysteresis), which the quasi-static model does not keep;
* **external tip load** (:func:`loaded_statics`): force (N) and moment (N·mm) at the tip in the
  base frame, e.g. the hung weights of Fig. 13/14 or a tool's reaction. Each joint is then a rod
  with the paper's compliances per unit length, integrated from the base with the large-
  deflection lever arm of the load (``LOAD_SEGMENTS`` = 12 midpoint arcs per joint, 0.2 % from
  the cantilever's F L³/(3EI) at small loads; Newton on the tip position). Torsion about the
  axis and the coil's shear are rigid (the paper models neither). Used by the backends for envs
  with a load (force mode only).

What the model reproduces from the paper (tests in tests/test_helical_joint_model.py):

==================================  ==============================  ==========================================
quantity                            paper                           model
==================================  ==============================  ==========================================
correction factors λ_θ, λ_y         Table 3 per material            the same (``from_material``)
AlSi10Mg elastic limit (§II-D)      10 N (FEA)                      10.0 N (``stress_concentration`` fit)
18Ni300 at yield, FEA of Fig. 5     38.7 N                          38.9 N (independent of that fit)
workspace vs modulus (Fig. 8)       higher E, smaller workspace     yes, ordered by E
bending radius, metals (§III-D.1)   > 20 mm                         ≥ 24.1 mm over Fig. 8 (TC4 at 30/30 N)
θ, y vs tension (Fig. 6)            proportional                    proportional (μ = 0); sub-linear (μ > 0)
model error vs bend (Fig. 12)       small at small bends, grows     μ = 0.1, 18Ni300: 0.02 mm at 9°, 0.16 mm
                                    (cable friction)                at 28°, 0.62 mm at 55° (θ₀ − θ ≈ μθ₀²/2)
hung weights (Fig. 14 b, c)         higher E deflects less          yes: TC4 > 18Ni300 > 18Ni300-HT (mm, °)
weight vs displacement (Fig. 14 b)  "strong linear relationship"    linear within 2 % over 5-50 g
stiffness g/k (Fig. 14 a)           per material (figure only)      TC4 0.065, 18Ni300 0.080, 18Ni300-HT
                                                                    0.085, 316L (D_o 6, p 1.3) 0.108 N/mm
316L, large weights (Fig. 14 a)     plastic ("phase 2")             yields at 94 g (18Ni300-HT: 258 g)
==================================  ==============================  ==========================================

Where the paper's statements and its equations cannot both hold:

* assumption 1 (friction negligible) and the explanation of Fig. 12 (friction grows with the
  tension and bends the joint less than the model): the model keeps the choice as ``cable_mu``,
  0 by default; the paper gives no μ (the presets draw μ ∈ [0, 0.1], wide [0, 0.2]);
* Fig. 14's linear weight-displacement law holds in the model only while the deflection is
  small: with eq. (18)'s stiffness a TC4 joint drops 7.6 mm (18 % of l_0) under 50 g and 14.0 mm
  under 100 g, 11 % below the line through the small weights (large-deflection lever arm). The
  paper's weights are not given in its text; the model keeps the geometric non-linearity;
* the numbers of Figs. 12 and 14 are only in the figures, so the model is checked on their
  stated trends and orderings, not on values.

Units: mm, N, N·mm, rad, MPa (= N/mm²); energies in N·mm (= mJ).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np

from cj_envs.models._engines import load_kernels, resolve_engine
from cj_envs.models._params import param, validate_params

__all__ = [
    "Material",
    "MATERIALS",
    "IDEAL_LAMBDA_THETA",
    "IDEAL_LAMBDA_Y",
    "HelicalJointParams",
    "HelicalSeriesParams",
    "SeriesConfiguration",
    "bending_angle",
    "axial_compression",
    "bending_plane",
    "bending_radius",
    "arc_transform",
    "tip_pose",
    "JointConfiguration",
    "joint_configuration",
    "JointCoefficients",
    "JointStatics",
    "joint_statics",
    "SeriesCoefficients",
    "SeriesStatics",
    "series_statics",
    "max_stress",
    "nominal_bending_stress",
    "yield_ratio",
    "is_elastic",
    "max_elastic_force",
    "max_bending_angle",
    "friction_ratio",
    "LOAD_SEGMENTS",
    "LoadedStatics",
    "loaded_statics",
    "cable_displacements",
    "bending_angle_from_cable",
    "bending_radius_from_cable",
    "forces_from_cable_pulls",
    "bending_strain_energy",
    "axial_strain_energy",
    "series_configuration",
    "series_tip_pose",
    "series_cable_displacements",
    "series_forces_from_cable_pulls",
    "InverseResult",
    "direction_forces",
    "solve_tip_position",
    "series_solve_tip",
    "CABLE_ANGLES",
]


# ------------------------------------------------------------------------------------------
# materials: Table 2 (moduli, yield) and Table 3 (FEA correction factors)
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Material:
    """One printable metal: Table 2's moduli and yield strength, Table 3's correction factors."""

    name: str
    description: str
    E: float  # MPa, elastic modulus
    G: float  # MPa, shear modulus
    yield_strength: float  # MPa, mean of Table 2
    yield_spread: float  # MPa, the ± of Table 2
    lambda_theta: float  # -, bending-angle correction factor (Table 3)
    lambda_y: float  # -, axial-compression correction factor (Table 3)


def _material(name: str, description: str, E_gpa: float, G_gpa: float, yield_mpa: float,
              spread_mpa: float, lambda_theta: float, lambda_y: float) -> Material:
    # round away the binary noise of GPa → MPa (65.4e3 must read 65400.0)
    return Material(name, description, round(E_gpa * 1e3, 6), round(G_gpa * 1e3, 6), yield_mpa, spread_mpa,
                    lambda_theta, lambda_y)


#: The eight materials of Table 2 with Table 3's λ_θ, λ_y (E, G, yield in MPa). A read-only
#: mapping built from literals: importing it has no side effects.
MATERIALS: dict[str, Material] = {
    m.name: m
    for m in (
        _material("316L", "stainless steel 316L", 197.0, 75.8, 550.0, 50.0, 1.279, 1.063),
        _material("18Ni300", "maraging steel 18Ni300", 160.0, 61.5, 1050.0, 100.0, 1.280, 1.065),
        _material("18Ni300-HT", "maraging steel 18Ni300, aged 490 °C 6 h", 170.0, 65.4, 1900.0, 100.0,
                  1.280, 1.065),
        _material("AlSi10Mg", "aluminium AlSi10Mg", 64.0, 24.1, 270.0, 30.0, 1.282, 1.060),
        _material("TC4", "titanium Ti-6Al-4V", 129.0, 49.2, 1000.0, 50.0, 1.280, 1.061),
        _material("In718", "Inconel 718", 186.0, 72.4, 800.0, 70.0, 1.278, 1.067),
        _material("In718-HT", "Inconel 718, solution treated and double aged", 195.0, 75.9, 1350.0, 100.0,
                  1.279, 1.067),
        _material("CoCrMo", "cobalt chrome CoCrMo", 222.0, 84.6, 900.0, 100.0, 1.280, 1.065),
    )
}

IDEAL_LAMBDA_THETA = 1.280  # -, the paper's material-independent λ_θ (§II-C)
IDEAL_LAMBDA_Y = 1.064  # -, the paper's material-independent λ_y (§II-C)

#: Angular positions (rad) of the four cable holes: +x, +y, −x, −y.
CABLE_ANGLES = np.array([0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi])

_DEFAULT_MATERIAL = MATERIALS["TC4"]


@dataclass(frozen=True)
class HelicalJointParams:
    """Geometry and material of one helical joint. Defaults: the paper's FEA joint in TC4.

    Geometry from §II-C (D_o, D_I, pitch, N, l_0) and §III-A (hole); ``b`` is not given
    (MODELS.md default). The material fields default to TC4 (Table 2/3; the env default); build
    other materials with :meth:`from_material`.
    """

    D_o: float = param(5.0, "mm", "outer coil diameter", positive=True)
    D_I: float = param(1.2, "mm", "inner coil diameter", positive=True)
    pitch: float = param(1.4, "mm", "pitch of the helix", positive=True)
    N: int = param(30, "-", "number of active rings", positive=True)
    l_0: float = param(43.15, "mm", "length of the flexible part (flat ends)", positive=True)
    b: float = param(0.8, "mm", "axial thickness of the rectangular section (assumption, MODELS.md)",
                     positive=True)
    hole: float = param(0.8, "mm", "threading-hole diameter d_o", positive=True)
    E: float = param(_DEFAULT_MATERIAL.E, "MPa", "elastic modulus (Table 2)", positive=True)
    G: float = param(_DEFAULT_MATERIAL.G, "MPa", "shear modulus (Table 2)", positive=True)
    yield_strength: float = param(_DEFAULT_MATERIAL.yield_strength, "MPa", "yield strength (Table 2 mean)",
                                  positive=True)
    lambda_theta: float = param(_DEFAULT_MATERIAL.lambda_theta, "-",
                                "bending correction factor λ_θ (Table 3)", positive=True)
    lambda_y: float = param(_DEFAULT_MATERIAL.lambda_y, "-", "compression correction factor λ_y (Table 3)",
                            positive=True)
    stress_concentration: float = param(
        3.53, "-", "peak/nominal bending stress at the threading holes (assumption: calibrated so that "
        "AlSi10Mg yields at 10 N, the paper's FEA)", low=1.0,
    )
    cable_mu: float = param(
        0.0, "-", "friction coefficient of the cables in the threading holes: capstan over each cable's wrap "
        "(0 = the paper's assumption 1, frictionless)", low=0.0,
    )
    material: str = param(_DEFAULT_MATERIAL.name, "", "name of the MATERIALS entry the material fields "
                          "came from (a label: replacing E or G does not change it)")

    RANDOMIZATION_GROUPS: ClassVar[dict[str, tuple[str, ...]]] = {
        "modulus": ("E", "G"),
        "lambda": ("lambda_theta", "lambda_y"),
        "friction": ("cable_mu",),
    }
    #: ``{"material": {"dist": "choice", "values": [...]}}`` swaps the material (cj_envs.randomization)
    RANDOMIZATION_CHOICES: ClassVar[dict[str, str]] = {"material": "with_material"}

    def __post_init__(self) -> None:
        validate_params(self)
        if isinstance(self.N, bool) or int(self.N) != self.N:
            raise ValueError(f"HelicalJointParams.N = {self.N!r} must be a whole number of rings")
        if self.D_I >= self.D_o:
            raise ValueError(
                f"HelicalJointParams.D_I = {self.D_I} mm must be smaller than D_o = {self.D_o} mm"
            )
        if self.b >= self.pitch:
            raise ValueError(
                f"HelicalJointParams.b = {self.b} mm must be smaller than pitch = {self.pitch} mm "
                "(else the coils touch: no gap to bend)"
            )
        if self.b > self.a:
            raise ValueError(
                f"HelicalJointParams.b = {self.b} mm exceeds the section width a = {self.a} mm: eq. (9) "
                "needs b <= a"
            )
        if self.hole >= self.a:
            raise ValueError(
                f"HelicalJointParams.hole = {self.hole} mm must be smaller than the section width "
                f"a = {self.a} mm"
            )

    @classmethod
    def from_material(cls, name: str, **overrides: float) -> HelicalJointParams:
        """Params with E, G, yield strength, λ_θ, λ_y of material ``name`` (a :data:`MATERIALS` key).

        ``overrides`` replace any field afterwards (geometry or material).
        """
        base = cls().with_material(name)
        return dataclasses.replace(base, **overrides) if overrides else base

    def with_material(self, name: str) -> HelicalJointParams:
        """The same geometry in material ``name``: E, G, yield strength, λ_θ, λ_y of its table row."""
        if name not in MATERIALS:
            raise ValueError(f"unknown material {name!r}; known: {', '.join(MATERIALS)}")
        m = MATERIALS[name]
        return dataclasses.replace(self, E=m.E, G=m.G, yield_strength=m.yield_strength,
                                   lambda_theta=m.lambda_theta, lambda_y=m.lambda_y, material=m.name)

    # --- derived section and coil quantities ---
    @property
    def D(self) -> float:
        """Mean coil diameter (D_o + D_I)/2 (mm); the cables run on it."""
        return 0.5 * (self.D_o + self.D_I)

    @property
    def a(self) -> float:
        """Radial width of the section (D_o − D_I)/2 (mm)."""
        return 0.5 * (self.D_o - self.D_I)

    @property
    def I(self) -> float:  # noqa: E743 - the paper's symbol
        """Second moment of the section a b³/12 (mm⁴)."""
        return self.a * self.b**3 / 12.0

    @property
    def K(self) -> float:
        """Torsion constant of the rectangular section, eq. (9) as printed (mm⁴)."""
        a, b = self.a, self.b
        return a * b**3 / 8.0 * (16.0 / 3.0 - 3.36 * (b / a) * (1.0 - b**4 / (12.0 * a**4)))

    @property
    def A(self) -> float:
        """Section area a·b (mm²)."""
        return self.a * self.b

    @property
    def bending_compliance(self) -> float:
        """dθ/dF_xy of eq. (18), π λ_θ N D²/4 · (1/EI + 1/GK) (rad/N)."""
        return math.pi * self.lambda_theta * self.N * self.D**2 / 4.0 * (
            1.0 / (self.E * self.I) + 1.0 / (self.G * self.K)
        )

    @property
    def axial_compliance(self) -> float:
        """dy/dF of eq. (19), π λ_y N D (D²/(4GK) + 1/(AG)) (mm/N)."""
        return math.pi * self.lambda_y * self.N * self.D * (
            self.D**2 / (4.0 * self.G * self.K) + 1.0 / (self.A * self.G)
        )


# ------------------------------------------------------------------------------------------
# input handling
# ------------------------------------------------------------------------------------------


def _as_finite(name: str, value: np.ndarray | float) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        bad = np.count_nonzero(~np.isfinite(arr))
        raise ValueError(f"{name} must be finite; got {bad} non-finite value(s)")
    return arr


def _forces(fx: np.ndarray | float, fy: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    return np.broadcast_arrays(_as_finite("fx", fx), _as_finite("fy", fy))


# ------------------------------------------------------------------------------------------
# statics, eqs. (16)-(20) and (12)
# ------------------------------------------------------------------------------------------


def friction_ratio(mu: np.ndarray | float, theta_frictionless: np.ndarray | float) -> np.ndarray:
    """θ/θ₀ = ln(1 + μθ₀)/(μθ₀) of a joint whose cables lose tension over their wrap (capstan).

    The cable tensions at a section s fall as T(s) = T_b e^{−μφ(s)}, φ(s) the bend accumulated from
    the base (each cable turns with the joint); the local curvature is proportional to the local
    moment, dφ/ds = (θ₀/l_0) e^{−μφ}, so e^{μθ} = 1 + μθ₀ at the tip: θ = ln(1 + μθ₀)/μ, with
    θ₀ = dθ/dF_xy · F_xy the frictionless angle of eq. (18) for the tensions at the base. The
    compression (19) falls by the same ratio (y = ∫ c_y F(s)/l_0 ds = y₀ θ/θ₀). 1 where μθ₀ = 0.
    """
    x = mu * theta_frictionless + 1e-300  # log1p(x)/x = 1 at x = 1e-300: no 0/0 at μθ₀ = 0
    return np.log1p(x) / x


def bending_angle(fx: np.ndarray | float, fy: np.ndarray | float,
                  params: HelicalJointParams = HelicalJointParams()) -> np.ndarray:
    """Eq. (18): θ = π λ_θ N F_xy D²/4 · (1/(EI) + 1/(GK)) (rad), F_xy = √(fx² + fy²) (N).

    With cable friction (``params.cable_mu`` = μ > 0) the tensions fall over the wrap and the
    joint bends by θ = ln(1 + μθ₀)/μ (:func:`friction_ratio`), θ₀ the value of eq. (18).
    """
    fx, fy = _forces(fx, fy)
    theta = params.bending_compliance * np.hypot(fx, fy)
    if np.any(params.cable_mu):
        theta = theta * friction_ratio(params.cable_mu, theta)
    return theta


def axial_compression(fx: np.ndarray | float, fy: np.ndarray | float,
                      params: HelicalJointParams = HelicalJointParams()) -> np.ndarray:
    """Eq. (19): y = π λ_y N F D (D²/(4GK) + 1/(AG)) (mm), F = |fx| + |fy| (N), eq. (17);
    with cable friction times :func:`friction_ratio` (the axial load falls like the moment)."""
    fx, fy = _forces(fx, fy)
    y = params.axial_compliance * (np.abs(fx) + np.abs(fy))
    if np.any(params.cable_mu):
        y = y * friction_ratio(params.cable_mu, params.bending_compliance * np.hypot(fx, fy))
    return y


def bending_plane(fx: np.ndarray | float, fy: np.ndarray | float) -> np.ndarray:
    """Eq. (20): β = atan2(fy, fx) ∈ (−π, π] (rad), the angle of the bending plane from x-o-z.

    Undefined without load; β = 0 is returned there (any value gives the same straight pose).
    """
    fx, fy = _forces(fx, fy)
    return np.arctan2(fy, fx)


def bending_radius(fx: np.ndarray | float, fy: np.ndarray | float,
                   params: HelicalJointParams = HelicalJointParams()) -> np.ndarray:
    """Eq. (12): r = (l_0 − y)/θ (mm); ``inf`` where θ = 0 (straight joint)."""
    theta = bending_angle(fx, fy, params)
    length = params.l_0 - axial_compression(fx, fy, params)
    return np.divide(length, theta, out=np.full_like(theta, np.inf), where=theta > 0.0)


# ------------------------------------------------------------------------------------------
# kinematics: the constant-curvature arc
# ------------------------------------------------------------------------------------------


def _rot_z(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(np.shape(angle) + (4, 4))
    out[..., 0, 0] = c
    out[..., 0, 1] = -s
    out[..., 1, 0] = s
    out[..., 1, 1] = c
    out[..., 2, 2] = 1.0
    out[..., 3, 3] = 1.0
    return out


def _stack_last(*columns: np.ndarray) -> np.ndarray:
    """``np.stack(columns, axis=-1)`` for same-shaped arrays, without its per-call overhead
    (the simulator's step stacks a few small arrays; the first column gives the shape)."""
    first = columns[0]
    out = np.empty((first.shape if type(first) is np.ndarray else np.shape(first)) + (len(columns),))
    for k, column in enumerate(columns):
        out[..., k] = column
    return out


class _Arc(NamedTuple):
    """A constant-curvature arc by its bending vector κ = θ (cos β, sin β) (rad) and length.

    The end frame R = Rz(β) Ry(θ) Rz(−β) has the columns x = (1 − k₂κ_x², −k₂κ_xκ_y, −mκ_x),
    y = (−k₂κ_xκ_y, 1 − k₂κ_y², −mκ_y), z = (mκ_x, mκ_y, cos θ) with the factors below, and
    the end position is p = (g κ_x, g κ_y, axial). The factors are even functions of θ written
    with the half angle and s = sin(θ/2)/(θ/2), so θ → 0 is exact (a straight segment along z),
    never 0/0, and no bending-plane angle is needed.
    """

    kx: np.ndarray  # rad, bending vector
    ky: np.ndarray
    g: np.ndarray  # mm/rad, lateral end offset per radian of κ: r (1 − cos θ)/θ = length s²/2
    axial: np.ndarray  # mm, axial end offset r sin θ = length s cos(θ/2)
    m: np.ndarray  # -, sin θ/θ = s cos(θ/2)
    ct: np.ndarray  # -, cos θ = 1 − 2 sin²(θ/2)
    k2: np.ndarray  # -, (1 − cos θ)/θ² = s²/2

    @classmethod
    def of(cls, kx: np.ndarray, ky: np.ndarray, theta: np.ndarray, length: np.ndarray) -> _Arc:
        """The arc with bending vector (kx, ky), θ = |κ| (given: callers have it) and ``length``."""
        # θ/2 + 1e-300 is θ/2 for every θ > 1e-280 and makes s = 1 (sin x = x) at θ = 0, not 0/0
        half = 0.5 * theta + 1e-300
        sin_h = np.sin(half)
        s = sin_h / half  # sin(θ/2)/(θ/2)
        m = s * np.cos(half)
        k2 = 0.5 * s * s
        ct = 1.0 - 2.0 * sin_h * sin_h  # cos θ from the half angle: one transcendental less
        return cls(kx=kx, ky=ky, g=length * k2, axial=length * m, m=m, ct=ct, k2=k2)

    @classmethod
    def with_friction(cls, kx: np.ndarray, ky: np.ndarray, theta: np.ndarray, l_0: np.ndarray,
                      y: np.ndarray, mu: np.ndarray) -> _Arc:
        """The end of a joint bent by θ = |κ| (rad) and compressed by y (mm) whose cable tensions
        fall as e^{−μφ} along it (:func:`friction_ratio`): the curvature falls from base to tip.

        With s the undeformed arc length, ds = (l_0/θ₀) e^{μφ} dφ and the local compression
        strain y₀ e^{−μφ}/l_0, so the end is p = ∫₀^θ [(l_0/θ₀) e^{μφ} − y₀/θ₀] (sin φ, cos φ) dφ in
        the bending plane. With w = (μ + i) θ/2 = a + ib, ∫₀^θ e^{(μ+i)φ} dφ = θ e^w sinh(w)/w,
        which is written with sinh(a)/a and sin(b)/b: no 0/0 at θ → 0 or μ → 0, and at μ = 0
        every term below reduces, bit for bit, to :meth:`of` (g = (l_0 − y) k₂, axial = (l_0 − y) m).
        The end frame is that of a constant-curvature arc with the same θ (the bend is planar).
        """
        half = 0.5 * theta + 1e-300
        sin_b, cos_b = np.sin(half), np.cos(half)
        s = sin_b / half
        m = s * cos_b
        k2 = 0.5 * s * s
        a = mu * half + 1e-300
        sinhc = np.sinh(a) / a
        cosh_a = np.cosh(a)
        q = 1.0 + mu * mu
        re_h = (mu * mu * (sinhc * cos_b - s) + (cosh_a - 1.0) * s) / q  # Re(sinh w / w) − s
        im_h = mu * (cosh_a * s - sinhc * cos_b) / q  # Im(sinh w / w)
        scale = l_0 / sinhc
        g = (scale - y) * k2 + scale * (0.5 * s * re_h + cos_b * im_h / (2.0 * half))
        axial = (scale - y) * m + scale * (cos_b * re_h - sin_b * im_h)
        return cls(kx=kx, ky=ky, g=g, axial=axial, m=m, ct=1.0 - 2.0 * sin_b * sin_b, k2=k2)

    def position(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """End position (mm), as components."""
        return self.g * self.kx, self.g * self.ky, self.axial

    def axis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """End axis R e_z (unit), as components."""
        return self.m * self.kx, self.m * self.ky, self.ct

    def rotate(self, v0: np.ndarray, v1: np.ndarray, v2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """R v for a vector v given in the arc's end frame, as components."""
        s = self.kx * v0 + self.ky * v1
        w = self.m * v2 - self.k2 * s
        return v0 + self.kx * w, v1 + self.ky * w, self.ct * v2 - self.m * s

    def frame(self) -> np.ndarray:
        """The 4×4 end frame (…, 4, 4)."""
        kx, ky, k2, m = self.kx, self.ky, self.k2, self.m
        T = np.zeros(np.broadcast(kx, ky, self.axial).shape + (4, 4))
        T[..., 0, 0] = 1.0 - k2 * kx * kx
        T[..., 0, 1] = T[..., 1, 0] = -k2 * kx * ky
        T[..., 1, 1] = 1.0 - k2 * ky * ky
        T[..., 0, 2], T[..., 1, 2], T[..., 2, 2] = m * kx, m * ky, self.ct
        T[..., 2, 0], T[..., 2, 1] = -m * kx, -m * ky
        T[..., 0, 3], T[..., 1, 3], T[..., 2, 3] = self.position()
        T[..., 3, 3] = 1.0
        return T


def arc_transform(theta: np.ndarray | float, beta: np.ndarray | float,
                  length: np.ndarray | float) -> np.ndarray:
    """4×4 end frame of a constant-curvature arc of ``length`` (mm) bent by θ (rad) in plane β.

    p = [r(1−cos θ)cos β, r(1−cos θ)sin β, r sin θ] with r = length/θ, and
    R = Rz(β) Ry(θ) Rz(−β) (no twist). Written with the half angle (see :class:`_Arc`), so
    θ → 0 is exact (a straight segment along z), never 0/0.
    """
    theta, beta, length = np.broadcast_arrays(
        _as_finite("theta", theta), _as_finite("beta", beta), _as_finite("length", length)
    )
    return _Arc.of(theta * np.cos(beta), theta * np.sin(beta), np.abs(theta), length).frame()


def tip_pose(fx: np.ndarray | float, fy: np.ndarray | float,
             params: HelicalJointParams = HelicalJointParams()) -> np.ndarray:
    """Tip frame (…, 4, 4) in the base frame under cable forces fx, fy (N).

    Constant curvature with θ of eq. (18), β of eq. (20) and the compressed arc length
    l_0 − y of eqs. (12), (19); position in mm. With cable friction the curvature falls from base
    to tip (:meth:`_Arc.with_friction`).
    """
    if np.any(params.cable_mu):  # the tensions fall along the joint: not one arc
        return joint_configuration(fx, fy, params).tip
    theta = bending_angle(fx, fy, params)
    return arc_transform(theta, bending_plane(fx, fy), params.l_0 - axial_compression(fx, fy, params))


@dataclass(frozen=True)
class JointCoefficients:
    """The constants of one joint's statics (eqs. 16-20), evaluated once from its params.

    :meth:`of` takes a :class:`HelicalJointParams` or the stacked params of
    :func:`cj_envs.models._params.stack_params` (fields that differ across a batch are arrays of
    shape (n,)); each field here then has that shape, or stays a scalar. Evaluating the derived
    properties once per params (not once per step) is what the simulator's step saves.
    """

    bending_compliance: np.ndarray | float  # rad/N, dθ/dF_xy of eq. (18)
    axial_compliance: np.ndarray | float  # mm/N, dy/dF of eq. (19)
    D: np.ndarray | float  # mm, mean coil diameter (the cables run at D/2)
    l_0: np.ndarray | float  # mm, unloaded length of the flexible part
    stress_per_newton: np.ndarray | float  # MPa/N, peak stress per newton of F_xy
    yield_strength: np.ndarray | float  # MPa
    lever: np.ndarray | float  # mm/N, (D/2)·dθ/dF_xy: a cable's path shortening per newton of bending load
    yield_per_newton: np.ndarray | float  # 1/N, peak stress / yield strength per newton of F_xy
    cable_mu: np.ndarray | float = 0.0  # -, cable/hole friction coefficient (capstan)

    @classmethod
    def of(cls, params: HelicalJointParams | JointCoefficients) -> JointCoefficients:
        """The coefficients of ``params`` (returned as is when they already are coefficients)."""
        if isinstance(params, cls):
            return params
        compliance, D = params.bending_compliance, params.D
        stress_per_newton = params.stress_concentration * _nominal_stress_per_newton(params)
        return cls(
            bending_compliance=compliance, axial_compliance=params.axial_compliance, D=D, l_0=params.l_0,
            stress_per_newton=stress_per_newton, yield_strength=params.yield_strength,
            lever=0.5 * D * compliance, yield_per_newton=stress_per_newton / params.yield_strength,
            cable_mu=params.cable_mu,
        )

    @property
    def has_friction(self) -> bool:
        """True when any joint of the batch has cable friction (the statics then take its path)."""
        mu = self.cable_mu  # the common types first: np.any's dispatch costs more than the test
        if type(mu) is float:
            return mu != 0.0
        return bool(mu.any()) if type(mu) is np.ndarray else bool(np.any(mu))


class JointStatics(NamedTuple):
    """What a simulator step needs of one joint under (fx, fy): see :func:`joint_statics`."""

    theta: np.ndarray  # (…) rad, eq. (18)
    compression: np.ndarray  # (…) mm, eq. (19)
    yield_ratio: np.ndarray  # (…) -, peak stress / yield strength
    tip_position: np.ndarray  # (…, 3) mm
    tip_axis: np.ndarray  # (…, 3) unit vector, the tip frame's z axis
    pulled: np.ndarray  # (…, 2) mm, signed path shortening of the cable each force's sign selects


def joint_statics(forces: np.ndarray, params: HelicalJointParams | JointCoefficients, *,
                  friction: bool | None = None, engine: str = "numpy") -> JointStatics:
    """The joint's equilibrium under cable forces (…, 2) = (fx, fy) (N), batched over leading axes.

    The same statics as :func:`joint_configuration` without the 4×4 frame, the bending-plane
    angle or the unloaded cables, and without input checks (the simulator's hot path: the
    caller passes finite float arrays). ``params`` may be coefficients (:class:`JointCoefficients`,
    batched for a batch of joints). ``pulled[..., k]``: the +x (+y) cable's shortening where
    ``f_k ≥ 0`` and minus the −x (−y) cable's where ``f_k < 0`` — of
    ΔL = y + (D/2)(κ_x cos ψ + κ_y sin ψ), κ = θ (cos β, sin β), at ψ = 0 or π, that is
    ``copysign(y, f_k) + (D/2) dθ/dF_xy · f_k``. With cable friction θ, y and these shortenings
    take :func:`friction_ratio` (the tip from :meth:`_Arc.with_friction`); the peak stress stays that
    of the base section, which carries the full tensions. ``friction`` (default: whether any
    ``cable_mu`` is non-zero) picks the path; the friction path at μ = 0 gives the same bits.

    ``engine``: ``"numpy"`` (default, the reference below), ``"numba"`` (the frictionless path
    of a (n, 2) batch as one compiled call, :mod:`cj_envs.models._helical_kernels`; agrees to
    1e-12, ``tests/test_helical_numba.py``; other shapes and the friction path run numpy) or
    ``"auto"`` (numba when installed). The backends resolve it once and pass ``"numpy"`` or
    ``"numba"``.
    """
    c = JointCoefficients.of(params)
    if friction is None:
        friction = c.has_friction
    if (engine != "numpy" and not friction and forces.ndim == 2
            and (engine == "numba" or resolve_engine(engine) == "numba")):
        return _joint_statics_numba(forces, c)
    fx, fy = forces[..., 0], forces[..., 1]
    f_xy = np.hypot(fx, fy)
    theta = c.bending_compliance * f_xy
    y = c.axial_compliance * (np.abs(fx) + np.abs(fy))
    if not friction:
        arc = _Arc.of(c.bending_compliance * fx, c.bending_compliance * fy, theta, c.l_0 - y)
        pulled = np.copysign(y[..., None], forces) + np.asarray(c.lever)[..., None] * forces
    else:  # every factor below is 1.0 where μ = 0: the same bits as the frictionless path
        ratio = friction_ratio(c.cable_mu, theta)
        theta, y = theta * ratio, y * ratio
        arc = _Arc.with_friction((c.bending_compliance * fx) * ratio, (c.bending_compliance * fy) * ratio, theta,
                                 c.l_0, y, c.cable_mu)
        pulled = np.copysign(y[..., None], forces) + np.asarray(c.lever)[..., None] * (forces * ratio[..., None])
    return JointStatics(theta=theta, compression=y, yield_ratio=c.yield_per_newton * f_xy,
                        tip_position=_stack_last(*arc.position()), tip_axis=_stack_last(*arc.axis()), pulled=pulled)


def _kernel_column(v) -> np.ndarray:
    """A coefficient as the kernel takes it: a float64 array of n rows or of 1 (a backend's
    coefficients already are: they pass as they are)."""
    if type(v) is np.ndarray and v.ndim == 1 and v.dtype == np.float64:
        return v
    return np.ascontiguousarray(np.asarray(v, dtype=float).reshape(-1))


_kernels = None


def _helical_kernels():
    """The compiled kernels module, imported once (the call per step would cost more than the kernel)."""
    global _kernels
    if _kernels is None:
        _kernels = load_kernels("cj_envs.models._helical_kernels", "the helical joint")
    return _kernels


_last_columns: list = [None, ()]  # the coefficients last passed to the joint kernel, and their columns


def _joint_statics_numba(forces: np.ndarray, c: JointCoefficients) -> JointStatics:
    """:func:`joint_statics`'s frictionless path on the numba engine (forces (n, 2)). A backend
    passes the same coefficients object every step (frozen; its arrays are updated in place, so
    the columns taken from it stay its own): they are looked up once."""
    kern = _helical_kernels()
    f = forces if (forces.dtype == np.float64 and forces.flags.c_contiguous) else np.ascontiguousarray(forces, float)
    if _last_columns[0] is c:
        cols = _last_columns[1]
    else:
        fields = (c.bending_compliance, c.axial_compliance, c.l_0, c.lever, c.yield_per_newton)
        cols = tuple(_kernel_column(v) for v in fields)
        # kept only when no column is a copy (a copy would miss the in-place updates of its field)
        _last_columns[:] = [c, cols] if all(a is v for a, v in zip(cols, fields, strict=True)) else [None, ()]
    return JointStatics(*kern.joint_statics_rows(f, *cols))


@dataclass(frozen=True)
class JointConfiguration:
    """Everything the statics give for one joint under (fx, fy), computed in one pass."""

    theta: np.ndarray  # rad, eq. (18)
    beta: np.ndarray  # rad, eq. (20)
    compression: np.ndarray  # mm, eq. (19)
    tip: np.ndarray  # (…, 4, 4) tip frame, mm
    cable_displacements: np.ndarray  # (…, 4) mm, +x, +y, −x, −y (see cable_displacements)
    max_stress: np.ndarray  # MPa
    yield_ratio: np.ndarray  # -


def joint_configuration(fx: np.ndarray | float, fy: np.ndarray | float,
                        params: HelicalJointParams = HelicalJointParams()) -> JointConfiguration:
    """:func:`bending_angle`, :func:`bending_plane`, :func:`axial_compression`,
    :func:`tip_pose`, :func:`cable_displacements`, :func:`max_stress` and :func:`yield_ratio` at
    once (the inputs are checked once). ``params`` may be batched (stacked) params."""
    fx, fy = _forces(fx, fy)
    c = JointCoefficients.of(params)
    f_xy = np.hypot(fx, fy)
    theta = c.bending_compliance * f_xy
    y = c.axial_compliance * (np.abs(fx) + np.abs(fy))
    bx, by = fx, fy
    if not c.has_friction:
        arc = _Arc.of(c.bending_compliance * fx, c.bending_compliance * fy, theta, c.l_0 - y)
    else:
        ratio = friction_ratio(c.cable_mu, theta)
        theta, y, bx, by = theta * ratio, y * ratio, fx * ratio, fy * ratio
        arc = _Arc.with_friction(c.bending_compliance * bx, c.bending_compliance * by, theta, c.l_0, y, c.cable_mu)
    stress = c.stress_per_newton * f_xy
    return JointConfiguration(
        theta=theta, beta=np.arctan2(fy, fx), compression=y, tip=arc.frame(),
        cable_displacements=_hole_shortening(y, c.lever, bx, by, CABLE_ANGLES),
        max_stress=stress, yield_ratio=stress / c.yield_strength,
    )


def _hole_shortening(y: np.ndarray, lever: np.ndarray | float, bx: np.ndarray, by: np.ndarray,
                     hole_angles: np.ndarray) -> np.ndarray:
    """Path shortening (…, k) of cables at ``hole_angles`` (k,) (rad) of a joint compressed by y
    (mm) and bent by κ = θ (cos β, sin β) = dθ/dF_xy · (bx, by): ΔL = y + (D/2) κ·(cos ψ, sin ψ).

    ``lever`` = (D/2)·dθ/dF_xy (mm/N); ``hole_angles`` may carry the batch axes too.
    """
    expand = np.expand_dims
    return expand(y, -1) + expand(lever * bx, -1) * np.cos(hole_angles) + expand(lever * by, -1) * np.sin(hole_angles)


# ------------------------------------------------------------------------------------------
# elastic limit
# ------------------------------------------------------------------------------------------


def _nominal_stress_per_newton(params: HelicalJointParams) -> float:
    """σ_nom / F_xy = (D/2)(b/2)/I (MPa/N), eq. (16)."""
    return 0.5 * params.D * (0.5 * params.b) / params.I


def nominal_bending_stress(fx: np.ndarray | float, fy: np.ndarray | float,
                           params: HelicalJointParams = HelicalJointParams()) -> np.ndarray:
    """σ_nom = M (b/2)/I with M = D F_xy/2, eq. (16) (MPa): the coil wire's bending stress."""
    fx, fy = _forces(fx, fy)
    return _nominal_stress_per_newton(params) * np.hypot(fx, fy)


def max_stress(fx: np.ndarray | float, fy: np.ndarray | float,
               params: HelicalJointParams = HelicalJointParams()) -> np.ndarray:
    """Peak stress (MPa): ``stress_concentration`` × :func:`nominal_bending_stress`.

    The factor stands for the concentration at the threading holes where the paper's FEA finds
    the peak von Mises stress (see the module docstring for its calibration).
    """
    return params.stress_concentration * nominal_bending_stress(fx, fy, params)


def yield_ratio(fx: np.ndarray | float, fy: np.ndarray | float,
                params: HelicalJointParams = HelicalJointParams()) -> np.ndarray:
    """Peak stress over yield strength (-); above 1 the joint deforms plastically."""
    return max_stress(fx, fy, params) / params.yield_strength


def is_elastic(fx: np.ndarray | float, fy: np.ndarray | float,
               params: HelicalJointParams = HelicalJointParams()) -> np.ndarray:
    """True where the peak stress stays at or below the yield strength (the model holds)."""
    return yield_ratio(fx, fy, params) <= 1.0


def max_elastic_force(params: HelicalJointParams = HelicalJointParams()) -> float:
    """Largest equivalent bending force F_xy (N) that keeps the peak stress at the yield strength."""
    return params.yield_strength / (params.stress_concentration * _nominal_stress_per_newton(params))


def max_bending_angle(params: HelicalJointParams = HelicalJointParams(), *, gap_only: bool = False) -> float:
    """Eq. (3): θ_max = 2 N p / D_o (rad), the coils' outer edges touching.

    Eq. (3) as printed closes the whole pitch; the coils only have the gap p − b to close, so
    ``gap_only=True`` returns 2 N (p − b)/D_o, the geometric stop of a section of thickness b.
    """
    closing = params.pitch - params.b if gap_only else params.pitch
    return 2.0 * params.N * closing / params.D_o


# ------------------------------------------------------------------------------------------
# cables: displacement kinematics, eqs. (1)-(2), and the model's inverse
# ------------------------------------------------------------------------------------------


def cable_displacements(fx: np.ndarray | float, fy: np.ndarray | float,
                        params: HelicalJointParams = HelicalJointParams()) -> np.ndarray:
    """Path shortening ΔL (…, 4) (mm) of the cables at +x, +y, −x, −y under forces fx, fy (N).

    A cable at hole angle ψ runs at D/2·cos(β − ψ) from the neutral axis towards the centre of
    curvature, so its length is (l_0 − y) − (D/2) θ cos(β − ψ), and
    ΔL = y + (D/2) θ cos(β − ψ). Without compression the pulled cable's ΔL gives eq. (1).
    Negative values are cables whose path lengthens (they must be paid out or stay slack).
    """
    fx, fy = _forces(fx, fy)
    y = axial_compression(fx, fy, params)
    if np.any(params.cable_mu):  # the bend falls with the tensions (friction_ratio)
        ratio = friction_ratio(params.cable_mu, params.bending_compliance * np.hypot(fx, fy))
        fx, fy = fx * ratio, fy * ratio
    return _hole_shortening(y, 0.5 * params.D * params.bending_compliance, fx, fy, CABLE_ANGLES)


def bending_angle_from_cable(delta_L: np.ndarray | float,
                             params: HelicalJointParams = HelicalJointParams()) -> np.ndarray:
    """Eq. (1): θ = 2ΔL/D (rad) from the pulled cable's displacement ΔL (mm), compression ignored."""
    return 2.0 * _as_finite("delta_L", delta_L) / params.D


def bending_radius_from_cable(delta_L: np.ndarray | float,
                              params: HelicalJointParams = HelicalJointParams()) -> np.ndarray:
    """Eq. (2): r = l_0 D/(2ΔL) (mm), compression ignored; ``inf`` where ΔL = 0."""
    dL = _as_finite("delta_L", delta_L)
    if np.any(dL < 0):
        raise ValueError("delta_L must be >= 0 (the pulled cable shortens)")
    return np.divide(params.l_0 * params.D, 2.0 * dL, out=np.full_like(dL, np.inf), where=dL > 0)


def forces_from_cable_pulls(
    pull_x: np.ndarray | float, pull_y: np.ndarray | float, params: HelicalJointParams = HelicalJointParams()
) -> tuple[np.ndarray, np.ndarray]:
    """Invert :func:`cable_displacements`: cable forces (fx, fy) (N) for commanded pulls (mm).

    ``pull_x > 0`` pulls the +x cable in by ``pull_x``, ``pull_x < 0`` the −x cable by
    ``|pull_x|`` (the sign convention of the forces); the cables not selected are slack. In each
    quadrant the active cables' ΔL is linear in (|fx|, |fy|):

        ΔL_x = (c_y + D c_θ/2)|fx| + c_y |fy|,   ΔL_y = c_y |fx| + (c_y + D c_θ/2)|fy|

    (c_θ, c_y the compliances of eqs. 18, 19). Cables cannot push: where the 2×2 solution asks
    for a negative tension (a pull smaller than the compression the other cable causes), that
    cable is slack (zero force) and the other axis is solved alone — the exact non-negative
    solution, closed form. The slack cable's path then shortens by more than its pull. With cable
    friction (``cable_mu`` > 0) the taut set and the bend are those of the frictionless joint and
    the tensions are larger by expm1(μθ)/(μθ) (:func:`friction_ratio` inverted): closed form too.
    ``params`` may be :class:`JointCoefficients`.
    """
    px, py = np.broadcast_arrays(_as_finite("pull_x", pull_x), _as_finite("pull_y", pull_y))
    ux, uy = np.abs(px), np.abs(py)
    c = params.axial_compliance
    d = c + 0.5 * params.D * params.bending_compliance
    det = d * d - c * c
    fx_abs = (d * ux - c * uy) / det
    fy_abs = (d * uy - c * ux) / det
    slack_x = fx_abs < 0.0
    slack_y = fy_abs < 0.0
    fx_abs = np.where(slack_x, 0.0, np.where(slack_y, ux / d, fx_abs))
    fy_abs = np.where(slack_y, 0.0, np.where(slack_x, uy / d, fy_abs))
    mu = getattr(params, "cable_mu", 0.0)
    if np.any(mu):
        # friction scales θ, y and the shortenings by one ratio, so the pulls give the frictionless
        # bend θ̂ and the base tensions follow from e^{μθ̂} = 1 + μθ₀: x = x̂ · expm1(μθ̂)/(μθ̂)
        v = mu * params.bending_compliance * np.hypot(fx_abs, fy_abs) + 1e-300
        gain = np.expm1(v) / v
        fx_abs, fy_abs = fx_abs * gain, fy_abs * gain
    return np.copysign(fx_abs, px), np.copysign(fy_abs, py)


# ------------------------------------------------------------------------------------------
# strain energies, eqs. (4)-(8) and (13)
# ------------------------------------------------------------------------------------------


def bending_strain_energy(f_xy: np.ndarray | float,
                          params: HelicalJointParams = HelicalJointParams()) -> np.ndarray:
    """Bending + torsion energy of the coil under M = D F_xy/2 (N·mm), eqs. (4)-(8), with λ_θ.

    U = ½(∫M dφ + ∫T dγ) = π λ_θ N F_xy² D³/16 · (1/EI + 1/GK) (half the sum of (6) and (8),
    the left side of (4)); Castigliano θ = ∂U/∂M = (2/D) ∂U/∂F_xy gives (18).
    """
    f = _as_finite("f_xy", f_xy)
    return 0.25 * params.bending_compliance * params.D * f**2


def axial_strain_energy(f_axial: np.ndarray | float,
                        params: HelicalJointParams = HelicalJointParams()) -> np.ndarray:
    """Eq. (13) with the overall factor λ_y: U = π λ_y N F² D (D²/(8GK) + 1/(2AG)) (N·mm).

    Castigliano y = ∂U/∂F gives eq. (14)/(19).
    """
    f = _as_finite("f_axial", f_axial)
    return 0.5 * params.axial_compliance * f**2


# ------------------------------------------------------------------------------------------
# two joints in series, Fig. 16
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class HelicalSeriesParams:
    """Two helical joints in series (Fig. 16): a stiff proximal and a dexterous distal joint.

    Defaults: the paper's combination, 18Ni300 heat-treated proximal, TC4 distal. The distal
    cables run through the proximal joint at holes rotated by ``cable_offset`` and load it too.
    """

    proximal: HelicalJointParams = param(
        HelicalJointParams.from_material("18Ni300-HT"), "", "joint at the base (control side)"
    )
    distal: HelicalJointParams = param(
        HelicalJointParams.from_material("TC4"), "", "joint at the tip (functional side)"
    )
    cable_offset: float = param(
        0.25 * math.pi, "rad", "angle of the distal cables' holes from the proximal ones (assumption: "
        "eight evenly spaced holes); the distal joint is mounted rotated by it", low=-math.pi, high=math.pi,
    )
    spacer_length: float = param(0.0, "mm", "rigid length between the joints (assumption)", low=0.0)
    # Factors on both joints' values: the flat fields through which domain randomization (which
    # replaces top-level scalar fields) reaches the nested joints. 1 = the joints as given.
    modulus_factor: float = param(1.0, "-", "multiplies E and G of both joints", positive=True)
    lambda_theta_factor: float = param(1.0, "-", "multiplies λ_θ of both joints", positive=True)
    lambda_y_factor: float = param(1.0, "-", "multiplies λ_y of both joints", positive=True)
    cable_mu: float = param(
        0.0, "-", "friction coefficient of the cables in every threading hole of both joints, added to each "
        "joint's own cable_mu (one set of cables runs through both)", low=0.0,
    )

    RANDOMIZATION_GROUPS: ClassVar[dict[str, tuple[str, ...]]] = {
        "modulus": ("modulus_factor",),
        "lambda": ("lambda_theta_factor", "lambda_y_factor"),
        "friction": ("cable_mu",),
    }
    RANDOMIZATION_CHOICES: ClassVar[dict[str, str]] = {
        "proximal_material": "with_proximal_material",
        "distal_material": "with_distal_material",
    }

    def __post_init__(self) -> None:
        validate_params(self)
        for name in ("proximal", "distal"):
            if not isinstance(getattr(self, name), HelicalJointParams):
                raise ValueError(f"HelicalSeriesParams.{name} must be a HelicalJointParams")

    def with_proximal_material(self, name: str) -> HelicalSeriesParams:
        """The series with the proximal joint printed in material ``name``."""
        return dataclasses.replace(self, proximal=self.proximal.with_material(name))

    def with_distal_material(self, name: str) -> HelicalSeriesParams:
        """The series with the distal joint printed in material ``name``."""
        return dataclasses.replace(self, distal=self.distal.with_material(name))

    def _effective(self, joint: HelicalJointParams) -> HelicalJointParams:
        factors = (self.modulus_factor, self.lambda_theta_factor, self.lambda_y_factor)
        mu = self.cable_mu
        if (not any(isinstance(v, np.ndarray) for v in factors) and all(v == 1.0 for v in factors)
                and not isinstance(mu, np.ndarray) and mu == 0.0):
            return joint  # the joint as given (stacked or not)
        stacked = any(isinstance(v, np.ndarray) for v in (*factors, mu)) or any(
            isinstance(getattr(joint, f.name), np.ndarray) for f in dataclasses.fields(joint)
        )
        changes = {"E": joint.E * self.modulus_factor, "G": joint.G * self.modulus_factor,
                   "lambda_theta": joint.lambda_theta * self.lambda_theta_factor,
                   "lambda_y": joint.lambda_y * self.lambda_y_factor,
                   "cable_mu": joint.cable_mu + mu}
        if not stacked:
            return dataclasses.replace(joint, **changes)
        # stacked params (stack_params): every element was validated when it was made and the
        # factors are positive, so the product is built as stack_params builds (no __post_init__)
        out = copy.copy(joint)
        for name, value in changes.items():
            object.__setattr__(out, name, value)
        return out

    @property
    def effective_proximal(self) -> HelicalJointParams:
        """The proximal joint with the factors applied (what the series functions use)."""
        return self._effective(self.proximal)

    @property
    def effective_distal(self) -> HelicalJointParams:
        """The distal joint with the factors applied (what the series functions use)."""
        return self._effective(self.distal)


@dataclass(frozen=True)
class SeriesConfiguration:
    """Statics and kinematics of the two-joint series; index 0 proximal, 1 distal on axis −1."""

    theta: np.ndarray  # (…, 2) rad, bending angles
    beta: np.ndarray  # (…, 2) rad, bending planes, each in its own joint's frame
    compression: np.ndarray  # (…, 2) mm, axial compressions
    bending_force: np.ndarray  # (…, 2) N, equivalent bending forces F_xy
    axial_force: np.ndarray  # (…, 2) N, axial loads F
    max_stress: np.ndarray  # (…, 2) MPa, peak stresses
    yield_ratio: np.ndarray  # (…, 2) -, peak stress / yield strength
    proximal_tip: np.ndarray  # (…, 4, 4) frame of the proximal joint's end in the base frame
    tip: np.ndarray  # (…, 4, 4) distal tip frame in the base frame (axes parallel to the base at rest)

    @property
    def is_elastic(self) -> np.ndarray:
        """True where neither joint exceeds its yield strength."""
        return np.all(self.yield_ratio <= 1.0, axis=-1)


@dataclass(frozen=True)
class SeriesCoefficients:
    """The constants of the series' statics, evaluated once from its params (see
    :class:`JointCoefficients`; stacked params give arrays over the batch)."""

    proximal: JointCoefficients  # the effective proximal joint (factors applied)
    distal: JointCoefficients  # the effective distal joint
    cable_offset: np.ndarray | float  # rad
    cos_offset: np.ndarray | float  # -
    sin_offset: np.ndarray | float  # -
    spacer_length: np.ndarray | float  # mm

    @classmethod
    def of(cls, params: HelicalSeriesParams | SeriesCoefficients) -> SeriesCoefficients:
        """The coefficients of ``params`` (returned as is when they already are coefficients)."""
        if isinstance(params, cls):
            return params
        return cls(
            proximal=JointCoefficients.of(params.effective_proximal),
            distal=JointCoefficients.of(params.effective_distal),
            cable_offset=params.cable_offset, cos_offset=np.cos(params.cable_offset),
            sin_offset=np.sin(params.cable_offset), spacer_length=params.spacer_length,
        )


class _SeriesLoads(NamedTuple):
    bx: np.ndarray  # N, the proximal joint's bending load (own + distal cables) in its frame, at its base
    by: np.ndarray  # N
    fx2: np.ndarray  # N, the distal joint's own cable forces (at the motors)
    fy2: np.ndarray  # N
    axial: np.ndarray  # (…, 2) N, axial loads at each joint's base, eq. (17)
    bending: np.ndarray  # (…, 2) N, F_xy at each joint's base, eq. (16)
    theta: np.ndarray  # (…, 2) rad, eq. (18) (with cable friction: friction_ratio)
    compression: np.ndarray  # (…, 2) mm, eq. (19) (with cable friction: friction_ratio)
    # the loads whose compliance gives each joint's bending vector κ = dθ/dF_xy · (b_x, b_y): the
    # base loads without friction (the same arrays), with it times friction_ratio (and, for the
    # distal joint, times the tension left after the proximal joint's wrap)
    b1x: np.ndarray
    b1y: np.ndarray
    b2x: np.ndarray
    b2y: np.ndarray
    friction: bool


def _series_loads(f: np.ndarray, c: SeriesCoefficients, friction: bool | None = None) -> _SeriesLoads:
    """What each joint of the series carries under forces f (…, 4) (see :func:`series_configuration`).

    With cable friction every tension falls by the same factor e^{−μ₁φ} over the proximal joint
    (all cables wrap its bend), so its bend stays planar and :func:`friction_ratio` holds for it;
    the distal cables enter the distal joint with e^{−μ₁θ₁} = 1/(1 + μ₁θ₁₀) of their tension.
    At μ = 0 every factor is 1.0 and the values are those of the frictionless path, bit for bit.
    ``friction`` (default: whether either joint has a non-zero ``cable_mu``) picks the path.
    """
    fx2, fy2 = f[..., 2], f[..., 3]
    bx = f[..., 0] + c.cos_offset * fx2 - c.sin_offset * fy2
    by = f[..., 1] + c.sin_offset * fx2 + c.cos_offset * fy2
    axial2 = np.abs(fx2) + np.abs(fy2)
    axial1 = np.abs(f[..., 0]) + np.abs(f[..., 1]) + axial2
    fxy1, fxy2 = np.hypot(bx, by), np.hypot(fx2, fy2)
    th1, th2 = c.proximal.bending_compliance * fxy1, c.distal.bending_compliance * fxy2
    y1, y2 = c.proximal.axial_compliance * axial1, c.distal.axial_compliance * axial2
    if friction is None:
        friction = c.proximal.has_friction or c.distal.has_friction
    if not friction:
        return _SeriesLoads(
            bx=bx, by=by, fx2=fx2, fy2=fy2, axial=_stack_last(axial1, axial2), bending=_stack_last(fxy1, fxy2),
            theta=_stack_last(th1, th2), compression=_stack_last(y1, y2), b1x=bx, b1y=by, b2x=fx2, b2y=fy2,
            friction=False,
        )
    mu1 = c.proximal.cable_mu
    r1 = friction_ratio(mu1, th1)
    entry = 1.0 / (1.0 + mu1 * th1)  # e^{−μ₁θ₁}: the tension left after the proximal wrap
    axial2, fxy2, th2, y2 = axial2 * entry, fxy2 * entry, th2 * entry, y2 * entry
    r2 = friction_ratio(c.distal.cable_mu, th2)
    s2 = entry * r2
    return _SeriesLoads(
        bx=bx, by=by, fx2=fx2, fy2=fy2, axial=_stack_last(axial1, axial2), bending=_stack_last(fxy1, fxy2),
        theta=_stack_last(th1 * r1, th2 * r2), compression=_stack_last(y1 * r1, y2 * r2),
        b1x=bx * r1, b1y=by * r1, b2x=fx2 * s2, b2y=fy2 * s2, friction=True,
    )


def _series_yield_ratio(loads: _SeriesLoads, c: SeriesCoefficients) -> np.ndarray:
    return _stack_last(c.proximal.yield_per_newton * loads.bending[..., 0],
                       c.distal.yield_per_newton * loads.bending[..., 1])


def _series_arcs(loads: _SeriesLoads, c: SeriesCoefficients) -> tuple[_Arc, _Arc]:
    """The proximal arc (bent by its own and the distal cables) and the distal one (in its frame)."""
    prox, dist = c.proximal.bending_compliance, c.distal.bending_compliance
    th, y = loads.theta, loads.compression
    if not loads.friction:
        return (_Arc.of(prox * loads.b1x, prox * loads.b1y, th[..., 0], c.proximal.l_0 - y[..., 0]),
                _Arc.of(dist * loads.b2x, dist * loads.b2y, th[..., 1], c.distal.l_0 - y[..., 1]))
    return (_Arc.with_friction(prox * loads.b1x, prox * loads.b1y, th[..., 0], c.proximal.l_0, y[..., 0],
                               c.proximal.cable_mu),
            _Arc.with_friction(dist * loads.b2x, dist * loads.b2y, th[..., 1], c.distal.l_0, y[..., 1],
                               c.distal.cable_mu))


def _series_forces(forces: np.ndarray | list[float]) -> np.ndarray:
    f = _as_finite("forces", forces)
    if f.shape[-1:] != (4,):
        raise ValueError(
            f"forces must have 4 entries on its last axis (fx1, fy1, fx2, fy2), got shape {f.shape}"
        )
    return f


def series_configuration(forces: np.ndarray | list[float],
                         params: HelicalSeriesParams = HelicalSeriesParams()) -> SeriesConfiguration:
    """Solve the series for cable forces ``forces[..., 4] = (fx1, fy1, fx2, fy2)`` (N).

    (fx1, fy1) drive the proximal joint in its frame, (fx2, fy2) the distal one in its own frame
    (rotated by ``cable_offset``). A frictionless cable passing a constant-curvature joint loads
    every section of it as if it ended there (free body of everything distal to a cut: the cut
    cable pulls along the axis at its hole), so the proximal joint sees the vector sum of its
    own cable forces and of the distal ones rotated into its frame for eqs. (16), (18), (20), and
    the sum of all tensions as its axial load (17), (19). The distal joint sees only its own.
    ``params`` may be batched (stacked) params.
    """
    f = _series_forces(forces)
    c = SeriesCoefficients.of(params)
    loads = _series_loads(f, c)
    th, y = loads.theta, loads.compression
    arc1, arc2 = _series_arcs(loads, c)
    T1, T2 = arc1.frame(), arc2.frame()
    offset, spacer = np.broadcast_arrays(np.asarray(c.cable_offset, dtype=float),
                                         np.asarray(c.spacer_length, dtype=float))
    mount = _rot_z(offset)  # the spacer along z, then the distal joint turned by the offset
    mount[..., 2, 3] = spacer
    tip = T1 @ mount @ T2 @ _rot_z(-offset)
    ratio = _series_yield_ratio(loads, c)
    yield_strength = np.stack([np.broadcast_to(c.proximal.yield_strength, ratio.shape[:-1]),
                               np.broadcast_to(c.distal.yield_strength, ratio.shape[:-1])], axis=-1)
    return SeriesConfiguration(
        theta=th, beta=np.stack([np.arctan2(loads.by, loads.bx), np.arctan2(loads.fy2, loads.fx2)], axis=-1),
        compression=y, bending_force=loads.bending, axial_force=loads.axial,
        max_stress=ratio * yield_strength, yield_ratio=ratio, proximal_tip=T1, tip=tip,
    )


class SeriesStatics(NamedTuple):
    """What a simulator step needs of the series under its forces: see :func:`series_statics`."""

    theta: np.ndarray  # (…, 2) rad
    compression: np.ndarray  # (…, 2) mm
    yield_ratio: np.ndarray  # (…, 2) -
    proximal_end: np.ndarray  # (…, 3) mm, end of the proximal joint
    tip_position: np.ndarray  # (…, 3) mm
    tip_axis: np.ndarray  # (…, 3) unit vector, the tip frame's z axis
    pulled: np.ndarray  # (…, 4) mm, signed path shortening of the cable each force's sign selects


def series_statics(forces: np.ndarray, params: HelicalSeriesParams | SeriesCoefficients, *,
                   friction: bool | None = None, engine: str = "numpy") -> SeriesStatics:
    """The series' equilibrium under forces (…, 4) (N), batched: :func:`series_configuration`
    without the 4×4 frames or the bending-plane angles, and without input checks (the
    simulator's hot path: finite float arrays). ``pulled`` as in :func:`joint_statics`: the
    shortening :func:`series_cable_displacements` gives for the cable each force's sign selects
    (negated for the −x, −y cables). ``friction``: as in :func:`joint_statics` (default: whether
    any ``cable_mu`` is non-zero; the friction path at μ = 0 gives the same bits). ``engine``:
    as in :func:`joint_statics` (numba: the frictionless path of a (n, 4) batch compiled)."""
    c = SeriesCoefficients.of(params)
    if friction is None:
        friction = c.proximal.has_friction or c.distal.has_friction
    if (engine != "numpy" and not friction and forces.ndim == 2
            and (engine == "numba" or resolve_engine(engine) == "numba")):
        return _series_statics_numba(forces, c)
    loads = _series_loads(forces, c, friction)
    y = loads.compression
    arc1, arc2 = _series_arcs(loads, c)
    co, so = c.cos_offset, c.sin_offset
    # the distal arc's end position and axis turned by the mount (Rz(offset)), above the spacer
    p0, p1, p2 = arc2.position()
    a0, a1, a2 = arc2.axis()
    position = arc1.rotate(co * p0 - so * p1, so * p0 + co * p1, p2 + c.spacer_length)
    end = arc1.position()
    bx, by, fx2, fy2 = loads.b1x, loads.b1y, loads.b2x, loads.b2y
    y1, y_both = y[..., 0], y[..., 0] + y[..., 1]
    lever1, lever2 = c.proximal.lever, c.distal.lever
    pulled = _stack_last(
        np.copysign(y1, forces[..., 0]) + lever1 * bx,
        np.copysign(y1, forces[..., 1]) + lever1 * by,
        np.copysign(y_both, forces[..., 2]) + lever1 * (bx * co + by * so) + lever2 * fx2,
        np.copysign(y_both, forces[..., 3]) + lever1 * (by * co - bx * so) + lever2 * fy2,
    )
    return SeriesStatics(
        theta=loads.theta, compression=y, yield_ratio=_series_yield_ratio(loads, c),
        proximal_end=_stack_last(*end),
        tip_position=_stack_last(*(e + q for e, q in zip(end, position, strict=True))),
        tip_axis=_stack_last(*arc1.rotate(co * a0 - so * a1, so * a0 + co * a1, a2)),
        pulled=pulled,
    )


def _series_statics_numba(forces: np.ndarray, c: SeriesCoefficients) -> SeriesStatics:
    """:func:`series_statics`'s frictionless path on the numba engine (forces (n, 4)). The
    coefficients' columns are looked up once per coefficients object, as in :func:`_joint_statics_numba`."""
    kern = _helical_kernels()
    f = forces if (forces.dtype == np.float64 and forces.flags.c_contiguous) else np.ascontiguousarray(forces, float)
    if _last_series_columns[0] is c:
        cols = _last_series_columns[1]
    else:
        p, d = c.proximal, c.distal
        fields = (p.bending_compliance, p.axial_compliance, p.l_0, p.lever, p.yield_per_newton,
                  d.bending_compliance, d.axial_compliance, d.l_0, d.lever, d.yield_per_newton,
                  c.cos_offset, c.sin_offset, c.spacer_length)
        cols = tuple(_kernel_column(v) for v in fields)
        # kept only when no column is a copy (a copy would miss the in-place updates of its field)
        _last_series_columns[:] = [c, cols] if all(a is v for a, v in zip(cols, fields, strict=True)) else [None, ()]
    return SeriesStatics(*kern.series_statics_rows(f, *cols))


_last_series_columns: list = [None, ()]  # as ``_last_columns``, for the series kernel


def series_tip_pose(forces: np.ndarray | list[float],
                    params: HelicalSeriesParams = HelicalSeriesParams()) -> np.ndarray:
    """Distal tip frame (…, 4, 4) of the series for forces (fx1, fy1, fx2, fy2) (N)."""
    return series_configuration(forces, params).tip


def series_cable_displacements(forces: np.ndarray | list[float],
                               params: HelicalSeriesParams = HelicalSeriesParams()) -> np.ndarray:
    """Path shortening (…, 8) (mm): proximal cables +x, +y, −x, −y, then the distal ones.

    A distal cable shortens over both joints: y₁ + (D₁/2) θ₁ cos(β₁ − φ − ψ) in the proximal
    joint (its hole at φ + ψ there) plus y₂ + (D₂/2) θ₂ cos(β₂ − ψ) in the distal one; the
    spacer is rigid.
    """
    f = _series_forces(forces)
    c = SeriesCoefficients.of(params)
    loads = _series_loads(f, c)
    y = loads.compression
    lever1, lever2 = c.proximal.lever, c.distal.lever
    own = _hole_shortening(y[..., 0], lever1, loads.b1x, loads.b1y, CABLE_ANGLES)
    through = _hole_shortening(y[..., 0], lever1, loads.b1x, loads.b1y,
                               np.expand_dims(c.cable_offset, -1) + CABLE_ANGLES)
    in_distal = _hole_shortening(y[..., 1], lever2, loads.b2x, loads.b2y, CABLE_ANGLES)
    return np.concatenate([own, through + in_distal], axis=-1)


#: the 16 sets of taut cables, most taut first (most commands keep every pulled cable taut)
_TAUT_SETS = np.array(
    [[(m >> k) & 1 for k in range(4)] for m in sorted(range(16), key=lambda m: -bin(m).count("1"))], dtype=bool
)


def _series_pull_matrix(s: np.ndarray, c: SeriesCoefficients, batch: tuple[int, ...],
                        scale1: np.ndarray | None = None, scale2: np.ndarray | None = None) -> np.ndarray:
    """A (n, 4, 4) of ΔL = A x: the pulled cables' path shortenings per newton of tension.

    A = a₁ 11ᵀ + h₁ WᵀW + [0, 0; 0, a₂ 11ᵀ + h₂ I] with a the axial and h = (D/2) dθ/dF_xy the
    bending compliances, W (2 × 4) the pulled cables' force directions in the proximal frame:
    (s₀, 0), (0, s₁), s₂ (cos φ, sin φ), s₃ (−sin φ, cos φ), so WᵀW is the identity plus the
    cross terms between the proximal and the distal cables. With cable friction the proximal
    terms scale by ``scale1`` (n,) (its friction ratio) and the distal ones by ``scale2`` (n,)
    (the tension left after the proximal wrap times the distal friction ratio).
    """
    def rows(x):
        return np.broadcast_to(np.asarray(x, dtype=float), batch).reshape(-1)

    prox, dist = c.proximal, c.distal
    a1, a2 = rows(prox.axial_compliance), rows(dist.axial_compliance)
    h1, h2 = rows(prox.lever), rows(dist.lever)
    if scale1 is not None:
        a1, h1, a2, h2 = a1 * scale1, h1 * scale1, a2 * scale2, h2 * scale2
    co, so = rows(c.cos_offset), rows(c.sin_offset)
    n = s.shape[0]
    A = np.broadcast_to(a1[:, None, None], (n, 4, 4)).copy()
    A[:, range(4), range(4)] += h1[:, None]
    for i, j, cross in ((0, 2, s[:, 0] * s[:, 2] * co), (0, 3, -s[:, 0] * s[:, 3] * so),
                        (1, 2, s[:, 1] * s[:, 2] * so), (1, 3, s[:, 1] * s[:, 3] * co)):
        A[:, i, j] += h1 * cross
        A[:, j, i] += h1 * cross
    A[:, 2:, 2:] += a2[:, None, None]
    A[:, [2, 3], [2, 3]] += h2[:, None]
    return A


def _solve_taut(A: np.ndarray, u: np.ndarray, taut: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve A x = u on each row's taut cables, x = 0 on its slack ones: (x (n, 4), solved (n,)).

    The slack rows and columns are replaced by the identity (with a zero right-hand side), so
    every row solves one 4×4 system in a single batched call whatever its set. A singular row
    (degenerate params) is reported unsolved without touching the others, and never as NaN.
    """
    both = taut[:, :, None] & taut[:, None, :]
    M = np.where(both, A, np.eye(4))
    rhs = np.where(taut, u, 0.0)
    try:
        x = np.linalg.solve(M, rhs[..., None])[..., 0]
    except np.linalg.LinAlgError:  # one singular row fails the batched call: solve row by row
        x = np.empty_like(rhs)
        for k in range(len(x)):
            try:
                x[k] = np.linalg.solve(M[k], rhs[k])
            except np.linalg.LinAlgError:
                x[k] = np.nan
    solved = np.all(np.isfinite(x), axis=1)
    return np.where(solved[:, None], x, 0.0), solved


def _series_lcp(A: np.ndarray, u: np.ndarray, first: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tensions x ≥ 0 (n, 4) of the LCP x ≥ 0, A x − u ≥ 0, xᵀ(A x − u) = 0 and ok (n,): each row
    tries its set ``first`` then the 16 sets, most taut first, and leaves once one is feasible."""
    n = u.shape[0]
    x = np.zeros((n, 4))
    ok = np.zeros(n, dtype=bool)
    scale = np.maximum(np.max(u, axis=1), 1e-12)
    todo = np.arange(n)
    for attempt in range(1 + len(_TAUT_SETS)):
        if todo.size == 0:
            break
        sets = first[todo] if attempt == 0 else np.broadcast_to(_TAUT_SETS[attempt - 1], (todo.size, 4))
        A_t, u_t, scale_t = A[todo], u[todo], scale[todo]
        trial, solved = _solve_taut(A_t, u_t, sets)
        w = np.einsum("nij,nj->ni", A_t, trial) - u_t
        feasible = solved & np.all(
            ~sets | (trial * A_t[:, 0, 0, None] >= -1e-9 * scale_t[:, None]), axis=1
        ) & np.all(sets | (w >= -1e-9 * scale_t[:, None]), axis=1)
        done = todo[feasible]
        x[done] = np.maximum(trial[feasible], 0.0)
        ok[done] = True
        todo = todo[~feasible]
    return x, ok


def _series_friction_scales(x: np.ndarray, s: np.ndarray, c: SeriesCoefficients, rows) -> tuple[np.ndarray, np.ndarray]:
    """The pull matrix's scales (n,) of :func:`_series_pull_matrix` at tensions x (n, 4), signs s."""
    f = s * x
    co, so = rows(c.cos_offset), rows(c.sin_offset)
    bx = f[:, 0] + co * f[:, 2] - so * f[:, 3]
    by = f[:, 1] + so * f[:, 2] + co * f[:, 3]
    mu1 = rows(c.proximal.cable_mu)
    th1 = rows(c.proximal.bending_compliance) * np.hypot(bx, by)
    entry = 1.0 / (1.0 + mu1 * th1)
    th2 = rows(c.distal.bending_compliance) * np.hypot(f[:, 2], f[:, 3]) * entry
    return friction_ratio(mu1, th1), entry * friction_ratio(rows(c.distal.cable_mu), th2)


def _series_friction_fixed_point(x: np.ndarray, ok: np.ndarray, s: np.ndarray, u: np.ndarray,
                                 c: SeriesCoefficients, batch: tuple[int, ...], *, max_iter: int = 60,
                                 tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """With cable friction the pulled shortenings are A(x) x, A scaled by the friction ratios at
    the tensions x: iterate x ← LCP(A(x), u) from the frictionless solution, each row until its
    tensions change by less than ``tol`` × (1 + max x) (then frozen, so a row's result does not
    depend on the rest of the batch); rows that do not settle in ``max_iter`` are not ok."""
    def rows(v):
        return np.broadcast_to(np.asarray(v, dtype=float), batch).reshape(-1)

    x, ok = x.copy(), ok.copy()
    todo = np.flatnonzero(ok)
    ok[todo] = False
    for _ in range(max_iter):
        if todo.size == 0:
            break
        sub = _take_series_rows(c, batch, todo)
        scale1, scale2 = _series_friction_scales(x[todo], s[todo], sub, lambda v: v)
        A = _series_pull_matrix(s[todo], sub, (todo.size,), scale1, scale2)
        trial, solved = _series_lcp(A, u[todo], x[todo] > 0.0)
        change = np.max(np.abs(trial - x[todo]), axis=1)
        settled = solved & (change <= tol * (1.0 + np.max(trial, axis=1)))
        x[todo] = np.where(solved[:, None], trial, x[todo])
        ok[todo[settled]] = True
        todo = todo[solved & ~settled]
    return x, ok


def _take_series_rows(c: SeriesCoefficients, batch: tuple[int, ...], idx: np.ndarray) -> SeriesCoefficients:
    """The coefficients of the flattened batch's rows ``idx`` (every field an (len(idx),) array)."""
    def take(v):
        return np.broadcast_to(np.asarray(v, dtype=float), batch).reshape(-1)[idx]

    def joint(j: JointCoefficients) -> JointCoefficients:
        return JointCoefficients(**{f.name: take(getattr(j, f.name)) for f in dataclasses.fields(j)})

    return SeriesCoefficients(proximal=joint(c.proximal), distal=joint(c.distal), cable_offset=take(c.cable_offset),
                              cos_offset=take(c.cos_offset), sin_offset=take(c.sin_offset),
                              spacer_length=take(c.spacer_length))


def series_forces_from_cable_pulls(
    pulls: np.ndarray | list[float], params: HelicalSeriesParams = HelicalSeriesParams(), *,
    taut: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Invert :func:`series_cable_displacements`: forces (…, 4) (N) for pulls (…, 4) (mm).

    ``pulls = (px1, py1, px2, py2)``: the sign picks the cable of each pair (as for the forces),
    the magnitude is how far it is pulled in (the other cable of the pair is paid out, slack).
    A taut cable whose path lengthens (possible for a proximal cable when the distal tensions bend
    the proximal joint away from it) has no positive pull and is outside this parametrization:
    commanded pulls are ≥ 0 shortenings. Within a sign pattern the pulled cables' path
    shortenings are linear in the tensions x = |f|, ΔL = A x, with A symmetric positive definite
    (A is the Hessian of the strain energy: Castigliano). A cable cannot push, so the tensions
    solve the linear complementarity problem x ≥ 0, A x − u ≥ 0, xᵀ(A x − u) = 0 (a slack cable's
    path shortens by at least its pull). It is solved exactly by trying sets of taut cables
    (the solution is unique for PD A), batched over leading axes: in each round every unsolved
    element tries its own set, and leaves the batch once that set satisfies the conditions.
    ``taut`` (…, 4) bool is a warm start, the set each element tries first (the simulator passes
    the taut cables of its previous step, so a step usually takes one round); then come the 16
    sets, most taut first. With cable friction the matrix depends on the tensions (the friction
    ratios), and the LCP is re-solved at the tensions found until they settle (a fixed point that
    contracts like μθ; :func:`_series_friction_fixed_point`). ``params`` may be batched (stacked)
    params or :class:`SeriesCoefficients`. Returns (forces, ok); ``ok`` is False where no set satisfied
    the conditions to 1e-9 (numerically degenerate A), and the forces there are zero: one
    element's failure leaves the others' solutions as they are.
    """
    u_signed = _as_finite("pulls", pulls)
    if u_signed.shape[-1:] != (4,):
        raise ValueError(f"pulls must have 4 entries on its last axis (px1, py1, px2, py2), got {u_signed.shape}")
    c = SeriesCoefficients.of(params)
    per_joint = [np.shape(getattr(j, name)) for j in (c.proximal, c.distal)
                 for name in ("axial_compliance", "bending_compliance", "D", "cable_mu")]
    batch = np.broadcast_shapes(u_signed.shape[:-1], np.shape(c.cos_offset), *per_joint)
    u_signed = np.broadcast_to(u_signed, batch + (4,))
    u = np.abs(u_signed).reshape(-1, 4)
    s = np.where(np.signbit(u_signed), -1.0, 1.0).reshape(-1, 4)
    A = _series_pull_matrix(s, c, batch)
    n = u.shape[0]
    first = np.ones((n, 4), dtype=bool) if taut is None else np.broadcast_to(
        np.asarray(taut, dtype=bool), batch + (4,)).reshape(-1, 4)
    x, ok = _series_lcp(A, u, first)
    if c.proximal.has_friction or c.distal.has_friction:
        x, ok = _series_friction_fixed_point(x, ok, s, u, c, batch)
    return (s * x).reshape(batch + (4,)), ok.reshape(batch)


# ------------------------------------------------------------------------------------------
# external tip load (a hung weight, a tool's reaction): the loaded chain
# ------------------------------------------------------------------------------------------

#: segments per joint of the loaded chain (the midpoint rule's error falls as 1/n²: 0.1 % of the
#: tip deflection of a cantilever at 12, see tests/test_helical_joint_model.py)
LOAD_SEGMENTS = 12


class LoadedStatics(NamedTuple):
    """The equilibrium under cable forces and a tip load (see :func:`loaded_statics`)."""

    theta: np.ndarray  # (B, n_joints) rad, angle between each joint's base and end axes
    compression: np.ndarray  # (B, n_joints) mm, shortening of each joint's centre line (< 0: stretched)
    yield_ratio: np.ndarray  # (B, n_joints) -, largest peak stress / yield strength along each joint
    proximal_end: np.ndarray  # (B, 3) mm, end of the first joint
    tip_position: np.ndarray  # (B, 3) mm
    tip_axis: np.ndarray  # (B, 3) unit vector
    pulled: np.ndarray  # (B, n_cables) mm, signed shortening of the cable each force's sign selects
    converged: np.ndarray  # (B,) bool


class _Stage(NamedTuple):
    bend: np.ndarray  # (B,) 1/(N·mm²), curvature per N·mm of moment: 2 dθ/dF_xy/(D l_0)
    axial: np.ndarray  # (B,) 1/N, compression strain per N of axial load: dy/dF / l_0
    half_D: np.ndarray  # (B,) mm
    h: np.ndarray  # (B,) mm, segment length
    mu: np.ndarray  # (B,) -, cable friction
    yield_per_moment: np.ndarray  # (B,) 1/(N·mm), peak stress / yield strength per N·mm of moment
    holes: tuple[tuple[int, np.ndarray, np.ndarray], ...]  # (cable k, cos ψ, sin ψ) in the stage's frame
    pre_length: np.ndarray | None  # (B,) mm of rigid spacer before the stage (None: first stage)
    pre_cos: np.ndarray | None  # (B,) the stage's mounting rotation about z before it
    pre_sin: np.ndarray | None


def _joint_stage(j: JointCoefficients, n: int, holes, pre=(None, None, None)) -> _Stage:
    def col(v):
        return np.broadcast_to(np.asarray(v, dtype=float), (n,))

    D, l_0 = col(j.D), col(j.l_0)
    return _Stage(bend=2.0 * col(j.bending_compliance) / (D * l_0), axial=col(j.axial_compliance) / l_0,
                  half_D=0.5 * D, h=l_0, mu=col(j.cable_mu), yield_per_moment=2.0 * col(j.yield_per_newton) / D,
                  holes=holes, pre_length=pre[0], pre_cos=pre[1], pre_sin=pre[2])


def _chain_stages(c: JointCoefficients | SeriesCoefficients, n: int) -> list[_Stage]:
    ones, zeros = np.ones(n), np.zeros(n)
    if isinstance(c, JointCoefficients):
        return [_joint_stage(c, n, ((0, ones, zeros), (1, zeros, ones)))]
    co, so = (np.broadcast_to(np.asarray(v, dtype=float), (n,)) for v in (c.cos_offset, c.sin_offset))
    spacer = np.broadcast_to(np.asarray(c.spacer_length, dtype=float), (n,))
    return [
        _joint_stage(c.proximal, n, ((0, ones, zeros), (1, zeros, ones), (2, co, so), (3, -so, co))),
        _joint_stage(c.distal, n, ((2, ones, zeros), (3, zeros, ones)), (spacer, co, so)),
    ]


def _tile_stage(st: _Stage, reps: int) -> _Stage:
    def t(v):
        return None if v is None else np.tile(v, reps)

    return _Stage(*(t(v) for v in st[:6]), tuple((k, t(a), t(b)) for k, a, b in st.holes), t(st.pre_length),
                  t(st.pre_cos), t(st.pre_sin))


def _advance(R: np.ndarray, p: np.ndarray, wx: np.ndarray, wy: np.ndarray, strain: np.ndarray,
             length: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, p) moved along an arc of ``length`` (undeformed, mm) with rotation rates (wx, wy) about
    the local x, y axes (1/mm) and axial strain ``strain``: bending towards +x is a rotation about +y."""
    kx, ky = wy * length, -wx * length
    arc = _Arc.of(kx, ky, np.hypot(kx, ky), length * (1.0 + strain))
    d = _stack_last(*arc.position())
    local = np.empty(kx.shape + (3, 3))
    local[:, 0, 0] = 1.0 - arc.k2 * kx * kx
    local[:, 0, 1] = local[:, 1, 0] = -arc.k2 * kx * ky
    local[:, 1, 1] = 1.0 - arc.k2 * ky * ky
    local[:, 0, 2], local[:, 1, 2], local[:, 2, 2] = arc.m * kx, arc.m * ky, arc.ct
    local[:, 2, 0], local[:, 2, 1] = -arc.m * kx, -arc.m * ky
    return R @ local, p + (R @ d[:, :, None])[:, :, 0]


def _integrate_chain(stages: list[_Stage], forces: np.ndarray, load: np.ndarray, tip: np.ndarray,
                     n_seg: int) -> dict[str, np.ndarray]:
    """One pass from the base to the tip with the internal moment taken about a guessed ``tip``
    (B, 3): M(s) = M_ext + (tip − p(s)) × F_ext plus the cables' (D/2) T(s) at their holes, the
    tensions T(s) = |f| e^{−Σμφ} falling over the wrap φ. Midpoint rule per segment."""
    B = forces.shape[0]
    F, M = load[:, :3], load[:, 3:]
    R = np.broadcast_to(np.eye(3), (B, 3, 3)).copy()
    p = np.zeros((B, 3))
    log_decay = np.zeros(B)
    tension = np.abs(forces)
    out_theta, out_y, out_ratio, end = [], [], [], None
    shortening = np.zeros_like(forces)  # per cable: the bending part, and below the compression part
    compression_seen = np.zeros_like(forces)
    for k_stage, st in enumerate(stages):
        if st.pre_length is not None:  # rigid spacer along z, then the mounting rotation
            p = p + R[:, :, 2] * st.pre_length[:, None]
            Rz = np.zeros((B, 3, 3))
            Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = (
                st.pre_cos, -st.pre_sin, st.pre_sin, st.pre_cos, 1.0)
            R = R @ Rz
        bx = sum(forces[:, k] * cs for k, cs, _ in st.holes)  # the cables' bending load in the local frame
        by = sum(forces[:, k] * sn for k, _, sn in st.holes)
        t_sum = sum(tension[:, k] for k, _, _ in st.holes)
        h = st.h / n_seg
        z0 = R[:, :, 2].copy()
        y = np.zeros(B)
        wx_sum, wy_sum = np.zeros(B), np.zeros(B)
        ratio = np.zeros(B)

        def rates(R_, p_, log_decay_, st=st, bx=bx, by=by, t_sum=t_sum):
            decay = np.exp(-log_decay_)
            m_ext = M + np.cross(tip - p_, F)
            mx = np.einsum("bi,bi->b", R_[:, :, 0], m_ext) - st.half_D * decay * by
            my = np.einsum("bi,bi->b", R_[:, :, 1], m_ext) + st.half_D * decay * bx
            strain = st.axial * (np.einsum("bi,bi->b", R_[:, :, 2], F) - decay * t_sum)
            return st.bend * mx, st.bend * my, strain, st.yield_per_moment * np.hypot(mx, my)

        for _ in range(n_seg):
            wx, wy, eps, r_a = rates(R, p, log_decay)
            R_h, p_h = _advance(R, p, wx, wy, eps, 0.5 * h)
            wx, wy, eps, r_m = rates(R_h, p_h, log_decay + st.mu * np.hypot(wx, wy) * 0.5 * h)
            R, p = _advance(R, p, wx, wy, eps, h)
            log_decay = log_decay + st.mu * np.hypot(wx, wy) * h
            y = y - eps * h
            wx_sum, wy_sum = wx_sum + wx * h, wy_sum + wy * h
            ratio = np.maximum(ratio, np.maximum(r_a, r_m))
        wx_end, wy_end, _, r_end = rates(R, p, log_decay)
        ratio = np.maximum(ratio, r_end)
        for k, cs, sn in st.holes:
            shortening[:, k] += st.half_D * (wy_sum * cs - wx_sum * sn)
            compression_seen[:, k] += y
        chord = np.sqrt(np.einsum("bi,bi->b", R[:, :, 2] - z0, R[:, :, 2] - z0))
        out_theta.append(2.0 * np.arcsin(np.minimum(0.5 * chord, 1.0)))
        out_y.append(y)
        out_ratio.append(ratio)
        if k_stage == 0:
            end = p.copy()
    sign = np.where(np.signbit(forces), -1.0, 1.0)
    return {"theta": np.stack(out_theta, -1), "compression": np.stack(out_y, -1),
            "yield_ratio": np.stack(out_ratio, -1), "proximal_end": end, "tip_position": p,
            "tip_axis": R[:, :, 2].copy(), "pulled": sign * compression_seen + shortening}


def loaded_statics(forces: np.ndarray, params, tip_load: np.ndarray, *, guess: np.ndarray | None = None,
                   segments: int = LOAD_SEGMENTS, tol_mm: float = 1e-9, max_iter: int = 30) -> LoadedStatics:
    """Equilibrium of one joint or the series under cable forces (B, 2 or 4) (N) and an external
    load at the tip ``tip_load`` (B, 6) = (F_x, F_y, F_z (N), M_x, M_y, M_z (N·mm)) in the base frame.

    The paper's model has no external load (its Fig. 14 hangs weights on the unactuated joint).
    Here each joint is a rod with the paper's compliances per unit length — curvature
    2 (dθ/dF_xy)/(D l_0) per N·mm of bending moment (eq. 18 with M = D F_xy/2, eq. 16) and
    compression strain (dy/dF)/l_0 per N of axial load (eq. 19) — loaded by the cables (the
    moment (D/2) T at each pulled cable's hole and the axial load T, with the tensions falling over
    the wrap when ``cable_mu`` > 0) and by the tip load, whose moment about a section is
    M_ext + (p_tip − p(s)) × F_ext (large deflections: the lever arm follows the deformed shape).
    Torsion about the joint's axis and the coil's shear are taken as rigid (the paper models
    neither). The shape is integrated from the base, ``segments`` arcs per joint with the moment
    at each midpoint; the unknown tip position in the moment is found by Newton iterations
    (finite-difference Jacobian), from ``guess`` (B, 3) (the previous step's tip: a warm start)
    or the unloaded tip. A row stops iterating once its residual is below ``tol_mm``, so a row's
    result does not depend on the rest of the batch; ``converged`` is False where it never was.
    Without load and friction the chain is the constant-curvature arc exactly (each segment is one).
    ``params``: params or coefficients of one joint (:class:`JointCoefficients`) or of the series.
    """
    if isinstance(params, (HelicalJointParams, JointCoefficients)):
        c = JointCoefficients.of(params)
    else:
        c = SeriesCoefficients.of(params)
    forces = np.asarray(forces, dtype=float)
    load = np.asarray(tip_load, dtype=float)
    B = forces.shape[0]
    stages = _chain_stages(c, B)
    if guess is None:
        unloaded = joint_statics(forces, c) if isinstance(c, JointCoefficients) else series_statics(forces, c)
        guess = unloaded.tip_position
    tip = np.array(guess, dtype=float, copy=True)
    result: dict[str, np.ndarray] | None = None
    converged = np.zeros(B, dtype=bool)
    todo = np.arange(B)
    step = 1e-6  # mm, the finite-difference step of the Jacobian
    for _ in range(max_iter):
        if todo.size == 0:
            break
        n = todo.size
        sub = [_Stage(*(None if v is None else v[todo] for v in st[:6]),
                      tuple((k, a[todo], b[todo]) for k, a, b in st.holes),
                      *(None if v is None else v[todo] for v in st[7:])) for st in stages]
        probes = np.concatenate([tip[todo]] + [tip[todo] + step * e for e in np.eye(3)])
        out = _integrate_chain([_tile_stage(st, 4) for st in sub], np.tile(forces[todo], (4, 1)),
                               np.tile(load[todo], (4, 1)), probes, segments)
        P = out["tip_position"].reshape(4, n, 3)
        residual = P[0] - tip[todo]
        if result is None:
            result = {k: np.zeros((B,) + v.shape[1:]) for k, v in out.items()}
        done = np.sqrt(np.einsum("bi,bi->b", residual, residual)) <= tol_mm
        for k, v in out.items():
            result[k][todo[done]] = v[:n][done]
        converged[todo[done]] = True
        # Newton on g(tip) = P(tip) − tip: J = dP/dtip − I
        J = np.stack([(P[1 + i] - P[0]) / step for i in range(3)], axis=-1) - np.eye(3)
        delta, solvable = _solve3(J, -residual)
        keep = ~done & solvable
        tip[todo[keep]] = tip[todo[keep]] + delta[keep]
        for k, v in out.items():  # the last evaluation stands for rows that never converge
            result[k][todo[~done]] = v[:n][~done]
        todo = todo[keep]
    return LoadedStatics(converged=converged, **result)


def _solve3(J: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x with J x = r for (n, 3, 3) J by Cramer's rule, and whether each J is invertible."""
    c0, c1, c2 = J[:, :, 0], J[:, :, 1], J[:, :, 2]
    det = np.einsum("bi,bi->b", c0, np.cross(c1, c2))
    ok = np.abs(det) > 1e-300
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    x = np.stack([np.einsum("bi,bi->b", r, np.cross(c1, c2)), np.einsum("bi,bi->b", c0, np.cross(r, c2)),
                  np.einsum("bi,bi->b", c0, np.cross(c1, r))], axis=-1) * inv[:, None]
    return x, ok


# ------------------------------------------------------------------------------------------
# inverse kinematics (the classical baselines' model inversion)
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class InverseResult:
    """A model inversion: the forces found, how far the model's tip is from the target, and
    whether the solver reports convergence (``converged``) — both must be read: an unreachable
    target converges to the closest reachable tip with a residual > 0."""

    forces: np.ndarray  # N, (2,) for one joint, (4,) for the series
    residual_mm: float  # mm, |model tip − target| at the forces found
    residual_deg: float  # deg, angle between the model's tip axis and the target axis (0 if none)
    converged: bool
    n_evaluations: int


def direction_forces(axis: np.ndarray | list[float],
                     params: HelicalJointParams = HelicalJointParams()) -> np.ndarray:
    """Cable forces (…, 2) (N) that point the tip's z-axis along ``axis`` (…, 3): closed form.

    The tip axis (sin θ cos β, sin θ sin β, cos θ) does not depend on the compression, so
    θ = arccos(a_z), β = atan2(a_y, a_x) and F_xy = θ / (dθ/dF_xy) of eq. (18) invert it exactly.
    """
    a = _as_finite("axis", axis)
    norm = np.linalg.norm(a, axis=-1)
    if a.shape[-1:] != (3,) or np.any(norm == 0):
        raise ValueError(f"axis must be non-zero vectors of 3 entries, got shape {a.shape}")
    a = a / norm[..., None]
    theta = np.arccos(np.clip(a[..., 2], -1.0, 1.0))
    beta = np.arctan2(a[..., 1], a[..., 0])
    f = theta / params.bending_compliance
    return np.stack([f * np.cos(beta), f * np.sin(beta)], axis=-1)


def _axis_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    cosang = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(min(1.0, max(-1.0, cosang))))


def _least_squares(residual, x0: np.ndarray, max_force: float | None, *, max_nfev: int):
    from scipy.optimize import least_squares

    if max_force is None:
        return least_squares(residual, x0, method="lm", xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=max_nfev)
    if not (math.isfinite(max_force) and max_force > 0):
        raise ValueError(f"max_force must be finite and > 0, got {max_force!r}")
    inside = np.clip(x0, -0.999 * max_force, 0.999 * max_force)
    return least_squares(residual, inside, method="trf", bounds=(-max_force, max_force), xtol=1e-12,
                         ftol=1e-12, gtol=1e-12, max_nfev=max_nfev)


def solve_tip_position(
    target: np.ndarray | list[float],
    params: HelicalJointParams = HelicalJointParams(),
    *,
    x0: np.ndarray | None = None,
    max_force: float | None = None,
    tol_mm: float = 1e-6,
) -> InverseResult:
    """Forces (fx, fy) (N) whose model tip reaches ``target`` (3,) (mm): Gauss-Newton/LM.

    Starts at ``x0`` (warm start: the previous solution) or, without one, at the arc geometry
    ignoring compression: β = atan2(y, x), θ = 2 atan2(√(x² + y²), z), F_xy from eq. (18).
    ``max_force`` (N) bounds each force (trust-region reflective solver then).
    ``converged`` means the residual is below ``tol_mm``.
    """
    p_star = _as_finite("target", target)
    if p_star.shape != (3,):
        raise ValueError(f"target must be one position of 3 entries (mm), got shape {p_star.shape}")
    if x0 is None:
        rho = math.hypot(p_star[0], p_star[1])
        theta = 2.0 * math.atan2(rho, p_star[2])
        beta = math.atan2(p_star[1], p_star[0])
        f = theta / params.bending_compliance
        x0 = np.array([f * math.cos(beta), f * math.sin(beta)])
    x0 = _as_finite("x0", x0).reshape(2)

    def residual(f: np.ndarray) -> np.ndarray:
        return tip_pose(f[0], f[1], params)[:3, 3] - p_star

    sol = _least_squares(residual, x0, max_force, max_nfev=200)
    r = float(np.linalg.norm(residual(sol.x)))
    return InverseResult(forces=sol.x, residual_mm=r, residual_deg=0.0, converged=bool(r <= tol_mm),
                         n_evaluations=int(sol.nfev))


def series_solve_tip(
    target: np.ndarray | list[float],
    params: HelicalSeriesParams = HelicalSeriesParams(),
    *,
    target_axis: np.ndarray | list[float] | None = None,
    x0: np.ndarray | None = None,
    max_force: float | None = None,
    regularization: float = 1e-3,
    axis_weight_mm: float = 20.0,
    tol_mm: float = 1e-3,
) -> InverseResult:
    """Forces (fx1, fy1, fx2, fy2) (N) that bring the series' tip to ``target`` (3,) (mm).

    Four forces for three coordinates: the redundancy is resolved by a small penalty
    ``regularization`` (mm per N) on the forces, which picks the low-force solution. With
    ``target_axis`` the tip direction is matched too (its error, a unit-vector difference,
    weighted by ``axis_weight_mm`` mm). Start: ``x0`` (warm start) or one arc through the target
    shared by the joints in proportion to their lengths. ``max_force`` (N) bounds each force
    (the drive's range). ``converged``: the position residual is below ``tol_mm`` (and the axis
    within 0.1° when asked).
    """
    p_star = _as_finite("target", target)
    if p_star.shape != (3,):
        raise ValueError(f"target must be one position of 3 entries (mm), got shape {p_star.shape}")
    a_star = None
    if target_axis is not None:
        a_star = _as_finite("target_axis", target_axis)
        if a_star.shape != (3,) or not np.linalg.norm(a_star) > 0:
            raise ValueError("target_axis must be a non-zero vector of 3 entries")
        a_star = a_star / np.linalg.norm(a_star)
    prox, dist = params.effective_proximal, params.effective_distal
    if x0 is None:
        rho = math.hypot(p_star[0], p_star[1])
        theta = 2.0 * math.atan2(rho, p_star[2])
        beta = math.atan2(p_star[1], p_star[0])
        share = prox.l_0 / (prox.l_0 + dist.l_0)
        f2 = theta * (1.0 - share) / dist.bending_compliance * np.array(
            [math.cos(beta - params.cable_offset), math.sin(beta - params.cable_offset)]
        )
        b1 = theta * share / prox.bending_compliance * np.array([math.cos(beta), math.sin(beta)])
        c, sn = math.cos(params.cable_offset), math.sin(params.cable_offset)
        f1 = b1 - np.array([c * f2[0] - sn * f2[1], sn * f2[0] + c * f2[1]])
        x0 = np.concatenate([f1, f2])
    x0 = _as_finite("x0", x0).reshape(4)

    def residual(f: np.ndarray) -> np.ndarray:
        T = series_tip_pose(f, params)
        parts = [T[:3, 3] - p_star]
        if a_star is not None:
            parts.append(axis_weight_mm * (T[:3, 2] - a_star))
        parts.append(regularization * f)
        return np.concatenate(parts)

    sol = _least_squares(residual, x0, max_force, max_nfev=400)
    T = series_tip_pose(sol.x, params)
    r = float(np.linalg.norm(T[:3, 3] - p_star))
    r_deg = _axis_angle_deg(T[:3, 2], a_star) if a_star is not None else 0.0
    ok = r <= tol_mm and (a_star is None or r_deg <= 0.1)
    return InverseResult(forces=sol.x, residual_mm=r, residual_deg=r_deg, converged=bool(ok),
                         n_evaluations=int(sol.nfev))
