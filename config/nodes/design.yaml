# Design node. design_file: design YAML (empty = the shipped config/examples/apo_example.yaml).
/**:
  ros__parameters:
    design_file: ""
