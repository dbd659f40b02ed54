# Domain randomization presets of cj_envs/HelicalReach-v0.
# Names: fields of cj_envs.models.helical_joint.HelicalJointParams, its RANDOMIZATION_GROUPS
# (modulus = E, G; lambda = lambda_theta, lambda_y; friction = cable_mu) and its
# RANDOMIZATION_CHOICES (material).
# Groups are factors on the nominal values; fields are absolute unless `relative: true`.
#
# moderate: the paper says printed joints do not match Table 2's averages; ±10 % on the moduli,
# ±5 % on the FEA correction factors (Table 3 spans only ±0.15 %, but λ absorbs the section
# defects of a real print), Table 2's yield spread (TC4: ±50 of 1000 MPa = ±5 %) and an SLM
# tolerance of ±0.02 mm on the 0.8 mm section thickness, and cable friction in the threading
# holes: the paper's model assumes none (smooth cables), its Fig. 12 error grows with the bend,
# which it puts down to that friction; μ is drawn as an absolute value (the "friction" group is a
# factor, and the nominal μ is 0). wide: about twice that.

nominal: {}

moderate:
  modulus: {dist: uniform, low: 0.9, high: 1.1}
  lambda: {dist: uniform, low: 0.95, high: 1.05}
  yield_strength: {dist: uniform, low: 0.95, high: 1.05, relative: true}
  b: {dist: uniform, low: 0.78, high: 0.82}                 # mm
  cable_mu: {dist: uniform, low: 0.0, high: 0.1}            # -, capstan over each cable's wrap

wide:
  modulus: {dist: uniform, low: 0.8, high: 1.2}
  lambda: {dist: uniform, low: 0.9, high: 1.1}
  yield_strength: {dist: uniform, low: 0.9, high: 1.1, relative: true}
  b: {dist: uniform, low: 0.76, high: 0.84}                 # mm
  cable_mu: {dist: uniform, low: 0.0, high: 0.2}            # -

# an unknown print: any of the metals that stay elastic over most of the ±30 N range
materials:
  material: {dist: choice, values: ["TC4", "18Ni300", "18Ni300-HT", "In718", "In718-HT", "CoCrMo"]}
