# The bearings of a gearbox, one twin_node each (launch/gearbox.launch.py config:=THIS_FILE).
# Per twin: namespace (required); name (default twin_node); params_file, relative to this
# file's directory or absolute (default twin_node.yaml); parameters, overriding that file
# (names and types of docs/node.md; floats with a decimal point); remappings of its inputs
# (shaft_speed, joint_states, radial_load, radial_load_wrench) to the rig's topics.
twins:
  - namespace: /gearbox/input_bearing
    params_file: twin_node.yaml
    parameters:
      bearing: '6304'
      speed_source: joint_state
      joint_name: input_shaft
      hardware_id: gearbox input bearing
    remappings:
      joint_states: /gearbox/joint_states
      radial_load: /gearbox/input_bearing/load
  - namespace: /gearbox/output_bearing
    params_file: twin_node.yaml
    parameters:
      bearing: '6304'
      speed_source: joint_state
      joint_name: output_shaft
      load_source: wrench
      load_axes: xy
      hardware_id: gearbox output bearing
      alarm.warn_pct: 15.0
    remappings:
      joint_states: /gearbox/joint_states
      radial_load_wrench: /gearbox/output_load_cell
