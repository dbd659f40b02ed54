# Domain randomization presets of cj_envs/HybridArmReach-v0 and its goal variants.
# Names: fields of cj_envs.models.hybrid_arm.HybridArmParams or its RANDOMIZATION_GROUPS
# (friction = guide_tube_mu; modulus = backbone_E, shaft_E; mass = disk_mass, wrist_mass,
# backbone_density; torsion = backbone_poisson, Cosserat kinematics only). Groups are factors on
# the nominal values; fields are absolute unless `relative: true`.
# moderate: NiTi and wound-shaft stiffness are the least known values (MODELS.md assumptions),
# the backbone's diameter too (the paper's parameter table was lost: Ø1.0 mm is an assumption,
# and bending stiffness goes as d^4), a modest spread of the guide tube's friction (its scale
# and how fast it grows with tension; the defaults are fitted to the paper's two conversions,
# 10 -> 6.96 N and 50 -> 15.22 N), machining tolerances on the masses, a payload of up to 10 g
# in the jaws (the paper hangs 1-200 g).
# wide: also the coupling of the shafts to the disks (a fraction of the parallel-axis term:
# 0.0005 adds up to 2050 N·mm^2 to the proximal units, 0.7x the backbone's EI) and the wiring
# radius.

nominal: {}

moderate:
  modulus: {dist: uniform, low: 0.85, high: 1.15}
  shaft_stiffness_factor: {dist: uniform, low: 0.8, high: 1.2, relative: true}
  backbone_diameter: {dist: uniform, low: 0.95, high: 1.1, relative: true}
  friction: {dist: uniform, low: 0.7, high: 1.4}
  guide_tube_tension_ref: {dist: uniform, low: 0.85, high: 1.15, relative: true}
  mass: {dist: uniform, low: 0.9, high: 1.1}
  payload_mass: {dist: uniform, low: 0.0, high: 10.0}      # g

wide:
  modulus: {dist: uniform, low: 0.7, high: 1.3}
  shaft_stiffness_factor: {dist: uniform, low: 0.6, high: 1.4, relative: true}
  shaft_steiner_fraction: {dist: uniform, low: 0.0, high: 0.0005}
  backbone_diameter: {dist: uniform, low: 0.9, high: 1.25, relative: true}
  friction: {dist: loguniform, low: 0.5, high: 2.0}
  guide_tube_tension_ref: {dist: uniform, low: 0.7, high: 1.3, relative: true}
  guide_tube_growth_exponent: {dist: uniform, low: 1.25, high: 2.0}
  mass: {dist: uniform, low: 0.8, high: 1.2}
  payload_mass: {dist: uniform, low: 0.0, high: 20.0}      # g
  wiring_radius: {dist: uniform, low: 0.97, high: 1.03, relative: true}
