# Domain randomization presets of cj_envs/HelicalReach2-v0 (the two-joint series of Fig. 16).
# Names: fields of cj_envs.models.helical_joint.HelicalSeriesParams, its RANDOMIZATION_GROUPS
# (modulus = modulus_factor, a factor on E and G of both joints; lambda = lambda_theta_factor,
# lambda_y_factor; friction = cable_mu, the cables' friction in both joints' holes) and its
# RANDOMIZATION_CHOICES (proximal_material, distal_material).
# Spreads as in HelicalReach.yml: moderate ±10 % moduli, ±5 % λ, cable friction μ in [0, 0.1];
# wide twice that, plus an assembly tolerance on the angle of the distal cable holes.

nominal: {}

moderate:
  modulus: {dist: uniform, low: 0.9, high: 1.1}
  lambda: {dist: uniform, low: 0.95, high: 1.05}
  cable_mu: {dist: uniform, low: 0.0, high: 0.1}            # -, capstan over each cable's wrap

wide:
  modulus: {dist: uniform, low: 0.8, high: 1.2}
  lambda: {dist: uniform, low: 0.9, high: 1.1}
  cable_offset: {dist: uniform, low: 0.7505, high: 0.8203}  # rad, pi/4 ± 2°
  cable_mu: {dist: uniform, low: 0.0, high: 0.2}            # -

materials:
  distal_material: {dist: choice, values: ["TC4", "18Ni300", "In718"]}
  proximal_material: {dist: choice, values: ["18Ni300-HT", "In718-HT"]}
