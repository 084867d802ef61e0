# Five heterogeneous robots in a small warehouse, for launching a team larger than the paper's
# (ros2 launch taskupdate_ros taskupdate.launch.py scenario:=.../five_robots.yaml) and the RViz view.
#
#   dock ---- aisle1 ---- aisle2 ---- shelf
#               |           |
#            charger ---- office
#
name: five_robots
description: a five-robot warehouse (scout, lifter, courier, inspector, picker)
workspace:
  regions: [dock, aisle1, aisle2, shelf, charger, office]
  moves:
    - [dock, aisle1, 1.0]
    - [aisle1, aisle2, 1.0]
    - [aisle2, shelf, 1.0]
    - [aisle1, charger, 1.2]
    - [aisle2, office, 1.2]
    - [charger, office, 1.0]
  stay_cost: 0.1
  positions:                  # metres, for plots and the RViz markers
    dock: [0.0, 2.0]
    aisle1: [2.0, 2.0]
    aisle2: [4.0, 2.0]
    shelf: [6.0, 2.0]
    charger: [2.0, 0.0]
    office: [4.0, 0.0]
capabilities:
  camera:
    initial: idle
    states: {idle: [], picture: [photo]}
    transitions: [[idle, picture, 0.5], [picture, idle, 0.0]]
  forks:
    initial: down
    states: {down: [], up: [lift]}
    transitions: [[down, up, 0.5], [up, down, 0.0]]
  gripper:
    initial: open
    states: {open: [], closed: [grasp]}
    transitions: [[open, closed, 0.5], [closed, open, 0.0]]
  scanner:
    initial: idle
    states: {idle: [], scanning: [scan]}
    transitions: [[idle, scanning, 0.5], [scanning, idle, 0.0]]
robots:
  scout:
    capabilities: [camera]
    start: {region: dock}
    task: ["F(shelf & photo)"]
  lifter:
    capabilities: [forks]
    start: {region: charger}
    task: ["F(dock & lift)"]
  courier:
    capabilities: [gripper]
    start: {region: office}
    task: ["F(aisle1 & grasp)"]
  inspector:
    capabilities: [scanner, camera]
    start: {region: aisle2}
    task: ["GF(shelf & scan) & GF(office & scan)"]
  picker:
    capabilities: [gripper, scanner]
    start: {region: shelf}
    task: ["F(aisle2 & grasp)"]
new_task:
  after_steps: 1
  subtasks:
    - "F(office & photo)"
    - "F(shelf & lift)"
    - "F(charger & grasp)"
    - "F(dock & scan)"
