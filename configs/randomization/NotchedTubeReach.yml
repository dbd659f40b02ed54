# Domain randomization presets of cj_envs/NotchedTubeReach-v0.
# Names: fields of cj_envs.models.notched_tube.NotchedTubeParams or its RANDOMIZATION_GROUPS
# (friction = mu; modulus = E; masses = tube_density). Groups are factors on the nominal values;
# fields are absolute unless `relative: true`.
# The paper gives μ = 0.3117 as the mean of 18 tests (their spread is in the lost Fig. 10);
# NiTi's modulus and density and the WEDM-cut beam thickness (±0.02 mm on 0.5 mm) are not given
# either: the moderate spreads below are assumptions of that order, wide doubles them.
# payload_mass: what the tool carries at the tip (g; its weight acts along gravity), unknown to
# the policy; the paper's wire loads go to 1.5 kg, so tens of grams are a small disturbance.

nominal: {}

moderate:
  friction: {dist: uniform, low: 0.8, high: 1.25}
  modulus: {dist: uniform, low: 0.9, high: 1.1}
  masses: {dist: uniform, low: 0.97, high: 1.03}
  beam_thickness: {dist: uniform, low: 0.97, high: 1.03, relative: true}
  payload_mass: {dist: uniform, low: 0.0, high: 10.0}       # g

wide:
  friction: {dist: loguniform, low: 0.6, high: 1.6}
  modulus: {dist: uniform, low: 0.8, high: 1.2}
  masses: {dist: uniform, low: 0.94, high: 1.06}
  beam_thickness: {dist: uniform, low: 0.94, high: 1.06, relative: true}
  wire_radius: {dist: uniform, low: 0.97, high: 1.03, relative: true}
  payload_mass: {dist: uniform, low: 0.0, high: 30.0}       # g
