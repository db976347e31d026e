# A two-stage gearbox, six bearings on three shafts, twinned in ONE process:
#   ros2 run bearing_twin gearbox_twin --gearbox config/gearbox_example.yaml
#   bearing-twin bench-node --gearbox config/gearbox_example.yaml     (CPU, real time)
# Format: docs/gearbox.md. Every twin is a twin_node (docs/node.md) in its namespace, with its
# topics, parameters, diagnostics and recording; all read their shaft speed from ONE
# sensor_msgs/JointState, /gearbox/joint_states, with the joints input_shaft,
# intermediate_shaft and output_shaft (rad/s). The radial load of each bearing of the input
# and intermediate shafts comes from its shaft's std_msgs/Float64 topic (N, the load on each
# of its two bearings); the output shaft's two roller bearings get a constant load that this
# process publishes on their own radial_load topics.

# node parameters of every twin (a twin's own parameters come after these)
parameters:
  integrator: implicit     # rk4 | implicit (node parameter, docs/node.md): implicit keeps all six
                           # in real time on one core (README, Speed); RK4 does not
  chunk_period: 0.01       # s
  speed_source: joint_state
  alarm:
    min_speed: 20.0        # rad/s: the slow output shaft is watched too
constant_load_rate: 10.0   # Hz of the constant loads

twins:
  # input shaft: two NTN 6304 deep groove ball bearings, light radial load, fast
  - namespace: /gearbox/input_de
    parameters: {bearing: '6304', joint_name: input_shaft, hardware_id: 'input shaft, drive end'}
    remappings: {joint_states: /gearbox/joint_states, radial_load: /gearbox/input_shaft/load}
  - namespace: /gearbox/input_nde
    parameters: {bearing: '6304', joint_name: input_shaft,
                 hardware_id: 'input shaft, non-drive end'}
    remappings: {joint_states: /gearbox/joint_states, radial_load: /gearbox/input_shaft/load}
  # intermediate shaft: two 6304 ball bearings
  - namespace: /gearbox/intermediate_de
    parameters: {bearing: '6304', joint_name: intermediate_shaft,
                 hardware_id: 'intermediate shaft, drive end'}
    remappings: {joint_states: /gearbox/joint_states,
                 radial_load: /gearbox/intermediate_shaft/load}
  - namespace: /gearbox/intermediate_nde
    parameters: {bearing: '6304', joint_name: intermediate_shaft,
                 hardware_id: 'intermediate shaft, non-drive end'}
    remappings: {joint_states: /gearbox/joint_states,
                 radial_load: /gearbox/intermediate_shaft/load}
  # output shaft: two 36-roller cylindrical roller bearings (Harris 1966), constant load
  - namespace: /gearbox/output_de
    parameters: {bearing: harris1966, joint_name: output_shaft,
                 hardware_id: 'output shaft, drive end'}
    remappings: {joint_states: /gearbox/joint_states}
    constant_load: 10000.0   # N
  - namespace: /gearbox/output_nde
    parameters: {bearing: harris1966, joint_name: output_shaft,
                 hardware_id: 'output shaft, non-drive end'}
    remappings: {joint_states: /gearbox/joint_states}
    constant_load: 10000.0   # N
