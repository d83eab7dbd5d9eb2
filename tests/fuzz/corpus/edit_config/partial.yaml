# an edit in YAML: anchors, flow and block lists, quoted numbers
steps: 10
seed: 3
object: "creature"
edit: tail
style: '7'
cameras:
  radius: [2.0, 2.5]
  elevation:
    - -10
    - 45.5
render:
  highlight: &colour [1.0, 0.2, 0.2]
  gray: *colour
  normalize: true
guidance:
  scorer: mock
  stage_params: [{model: a}, {sigma: 0.2}]
  weighting: uniform
ablation: {composition: in_series}
