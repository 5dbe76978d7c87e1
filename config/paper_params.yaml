# ROS 2 parameters of the paper experiment (GPI and LQR side by side, namespaces /gpi and /lqr).
# Generated from config/paper.yaml by: gpi-ros params config/paper.yaml --controllers gpi,lqr -o config/paper_params.yaml
# (test/test_stack.py checks it is up to date). Used by launch/paper.launch.py and ros2 run --params-file.
/gpi/plant_sim:
  ros__parameters:
    rate_hz: 1000.0
    clock_mode: realtime
    duration: 60.0
    exit_when_done: true
    x0: [0.1, 0.0, 0.0, 0.0]
    controller: gpi
    controllers: [gpi]
    cost.q: [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0,
      0.0, 1.0]
    cost.r: [1.0]
    min_subscribers: 1
    min_controllers: 1
    publish_clock: false
    plant.type: mass_spring
    plant.masses: [1.0, 1.0]
    plant.springs: [1.0, 1.0, 30.0]
    plant.actuated: [2]
/gpi/gpi_controller:
  ros__parameters:
    name: gpi
    model.n: 4
    model.m: 1
    model.b: [0.0, 0.0, 0.0, 1.0]
    cost.q: [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0,
      0.0, 1.0]
    cost.r: [1.0]
    W0: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4.0]
    learner.T: 6.6
    learner.n: 30
    learner.delta1: 1.0e-10
    learner.delta2: 1.0
    learner.mode: robust
    learner.sweeps: 1
    learner.detect_rise: 0.0
    learner.eager: false
    learner.probing.kind: none
/lqr/plant_sim:
  ros__parameters:
    rate_hz: 1000.0
    clock_mode: realtime
    duration: 60.0
    exit_when_done: true
    x0: [0.1, 0.0, 0.0, 0.0]
    controller: lqr
    controllers: [lqr]
    cost.q: [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0,
      0.0, 1.0]
    cost.r: [1.0]
    min_subscribers: 1
    min_controllers: 1
    publish_clock: false
    plant.type: mass_spring
    plant.masses: [1.0, 1.0]
    plant.springs: [1.0, 1.0, 30.0]
    plant.actuated: [2]
/lqr/lqr_controller:
  ros__parameters:
    name: lqr
    cost.q: [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0,
      0.0, 1.0]
    cost.r: [1.0]
    model.type: mass_spring
    model.masses: [1.0, 1.0]
    model.springs: [1.0, 1.0, 30.0]
    model.actuated: [2]
