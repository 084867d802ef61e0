# Generated: taskupdate_ros.experiments.generator.generate_scenario(7, 100, 10) (bench/scale.py, docs/results/scale.md)
name: scale_100
cost:
  suffix_weight: 0.0
workspace:
  regions:
  - room1
  - room2
  - room3
  - room4
  - room5
  moves:
  - - room1
    - room2
    - 2.5
  - - room1
    - room5
    - 2.6
  - - room2
    - room3
    - 2.0
  - - room2
    - room4
    - 2.0
  - - room3
    - room4
    - 1.0
  - - room4
    - room5
    - 0.6
  stay_cost: 0.0
capabilities:
  arm:
    initial: idle
    states:
      idle: []
      pick:
      - pick_up
      drop:
      - drop_off
      lever:
      - pull_lever
    transitions:
    - - idle
      - pick
      - 1.0
    - - pick
      - idle
      - 0.0
    - - idle
      - drop
      - 1.0
    - - drop
      - idle
      - 0.0
    - - idle
      - lever
      - 0.8
    - - lever
      - idle
      - 0.0
  scan:
    initial: idle
    states:
      idle: []
      scanning:
      - scan
    transitions:
    - - idle
      - scanning
      - 0.3
    - - scanning
      - idle
      - 0.0
  camera:
    initial: idle
    states:
      idle: []
      picture:
      - use_camera
    transitions:
    - - idle
      - picture
      - 0.5
    - - picture
      - idle
      - 0.0
robots:
  robot1:
    capabilities:
    - camera
    start:
      region: room4
    task:
    - F(room3 & use_camera & F(room2 & use_camera))
    - F(room4 & use_camera)
  robot2:
    capabilities:
    - scan
    start:
      region: room3
    task:
    - GF(room3 & scan) & GF(room4 & scan)
  robot3:
    capabilities:
    - arm
    - scan
    - camera
    start:
      region: room5
    task:
    - (!(room4 & drop_off) U (room5 & drop_off)) & F(room4 & drop_off)
  robot4:
    capabilities:
    - arm
    - scan
    - camera
    start:
      region: room4
    task:
    - GF(room2 & scan) & GF(room1 & pull_lever)
    - F(room3 & pick_up)
  robot5:
    capabilities:
    - scan
    - camera
    start:
      region: room3
    task:
    - F(room3 & scan & F(room2 & scan))
    - F(room1 & use_camera)
  robot6:
    capabilities:
    - arm
    - scan
    start:
      region: room3
    task:
    - F(room4 & drop_off & F(room2 & pick_up))
  robot7:
    capabilities:
    - arm
    - scan
    start:
      region: room1
    task:
    - GF(room2 & pick_up) & GF(room5 & pick_up)
  robot8:
    capabilities:
    - camera
    start:
      region: room1
    task:
    - F(room1 & use_camera)
  robot9:
    capabilities:
    - scan
    - camera
    start:
      region: room2
    task:
    - F(room1 & scan) & F(room4 & scan)
  robot10:
    capabilities:
    - scan
    start:
      region: room2
    task:
    - F(room1 & scan)
  robot11:
    capabilities:
    - scan
    - camera
    start:
      region: room4
    task:
    - F(room5 & use_camera & F(room1 & use_camera))
    - F(room3 & use_camera & F(room1 & scan))
  robot12:
    capabilities:
    - scan
    - camera
    start:
      region: room2
    task:
    - (!(room1 & scan) U (room2 & scan)) & F(room1 & scan)
    - F(room1 & use_camera) & F(room4 & use_camera)
  robot13:
    capabilities:
    - arm
    - scan
    start:
      region: room3
    task:
    - F(room3 & pull_lever & F(room5 & scan))
  robot14:
    capabilities:
    - camera
    start:
      region: room4
    task:
    - F(room5 & use_camera & F(room3 & use_camera))
    - F(room2 & use_camera) & F(room1 & use_camera)
  robot15:
    capabilities:
    - scan
    start:
      region: room2
    task:
    - GF(room3 & scan) & GF(room1 & scan)
    - F(room3 & scan & F(room1 & scan))
  robot16:
    capabilities:
    - arm
    - scan
    start:
      region: room4
    task:
    - (!(room2 & drop_off) U (room5 & drop_off)) & F(room2 & drop_off)
  robot17:
    capabilities:
    - scan
    - camera
    start:
      region: room5
    task:
    - F(room1 & scan)
    - F(room4 & use_camera) & F(room1 & scan)
  robot18:
    capabilities:
    - scan
    - camera
    start:
      region: room3
    task:
    - (!(room3 & use_camera) U (room1 & use_camera)) & F(room3 & use_camera)
    - (!(room1 & scan) U (room3 & scan)) & F(room1 & scan)
  robot19:
    capabilities:
    - arm
    - scan
    - camera
    start:
      region: room2
    task:
    - (!(room5 & scan) U (room2 & scan)) & F(room5 & scan)
  robot20:
    capabilities:
    - arm
    - scan
    - camera
    start:
      region: room2
    task:
    - F(room3 & use_camera) & F(room2 & pick_up)
  robot21:
    capabilities:
    - arm
    - scan
    - camera
    start:
      region: room2
    task:
    - F(room3 & scan) & F(room1 & pull_lever)
  robot22:
    capabilities:
    - scan
    - camera
    start:
      region: room1
    task:
    - F(room2 & use_camera) & F(room1 & scan)
    - F(room4 & scan)
  robot23:
    capabilities:
    - arm
    - scan
    start:
      region: room3
    task:
    - GF(room4 & scan) & GF(room2 & pull_lever)
    - F(room5 & pick_up) & F(room2 & drop_off)
  robot24:
    capabilities:
    - arm
    - scan
    - camera
    start:
      region: room5
    task:
    - F(room1 & pull_lever)
    - F(room1 & use_camera)
  robot25:
    capabilities:
    - scan
    - camera
    start:
      region: room1
    task:
    - (!(room1 & scan) U (room5 & scan)) & F(room1 & scan)
    - F(room5 & scan) & F(room1 & scan)
  robot26:
    capabilities:
    - scan
    - camera
    start:
      region: room2
    task:
    - F(room1 & scan) & F(room5 & scan)
    - F(room5 & use_camera & F(room1 & scan))
  robot27:
    capabilities:
    - arm
    - camera
    start:
      region: room4
    task:
    - F(room4 & pull_lever)
    - F(room2 & pick_up & F(room5 & pick_up))
  robot28:
    capabilities:
    - scan
    start:
      region: room2
    task:
    - (!(room3 & scan) U (room2 & scan)) & F(room3 & scan)
  robot29:
    capabilities:
    - arm
    - camera
    start:
      region: room1
    task:
    - F(room5 & pull_lever) & F(room2 & drop_off)
  robot30:
    capabilities:
    - scan
    - camera
    start:
      region: room3
    task:
    - F(room5 & use_camera)
    - F(room4 & use_camera)
  robot31:
    capabilities:
    - scan
    - camera
    start:
      region: room5
    task:
    - F(room5 & scan) & F(room2 & use_camera)
  robot32:
    capabilities:
    - arm
    - scan
    - camera
    start:
      region: room1
    task:
    - F(room1 & use_camera & F(room2 & pick_up))
    - F(room2 & use_camera) & F(room5 & scan)
  robot33:
    capabilities:
    - arm
    - camera
    start:
      region: room1
    task:
    - F(room2 & use_camera & F(room1 & pull_lever))
    - F(room1 & pull_lever)
  robot34:
    capabilities:
    - arm
    - scan
    - camera
    start:
      region: room4
    task:
    - F(room5 & pick_up) & F(room4 & use_camera)
  robot35:
    capabilities:
    - camera
    start:
      region: room1
    task:
    - F(room4 & use_camera & F(room1 & use_camera))
  robot36:
    capabilities:
    - arm
    start:
      region: room2
    task:
    - F(room3 & pick_up) & F(room2 & pull_lever)
    - F(room5 & pick_up)
  robot37:
    capabilities:
    - scan
    - camera
    start:
      region: room2
    task:
    - GF(room3 & scan) & GF(room5 & use_camera)
  robot38:
    capabilities:
    - arm
    start:
      region: room3
    task:
    - F(room4 & pull_lever) & F(room1 & drop_off)
  robot39:
    capabilities:
    - arm
    - scan
    start:
      region: room3
    task:
    - GF(room2 & scan) & GF(room4 & drop_off)
  robot40:
    capabilities:
    - scan
    - camera
    start:
      region: room1
    task:
    - F(room3 & use_camera)
    - (!(room3 & use_camera) U (room5 & use_camera)) & F(room3 & use_camera)
  robot41:
    capabilities:
    - arm
    - scan
    start:
      region: room4
    task:
    - F(room2 & drop_off) & F(room1 & pick_up)
  robot42:
    capabilities:
    - scan
    start:
      region: room4
    task:
    - GF(room5 & scan) & GF(room4 & scan)
    - F(room1 & scan)
  robot43:
    capabilities:
    - camera
    start:
      region: room5
    task:
    - GF(room3 & use_camera) & GF(room4 & use_camera)
  robot44:
    capabilities:
    - scan
    start:
      region: room5
    task:
    - F(room3 & scan)
  robot45:
    capabilities:
    - arm
    - scan
    - camera
    start:
      region: room1
    task:
    - (!(room3 & pick_up) U (room4 & pick_up)) & F(room3 & pick_up)
  robot46:
    capabilities:
    - camera
    start:
      region: room1
    task:
    - F(room1 & use_camera) & F(room2 & use_camera)
    - F(room4 & use_camera & F(room2 & use_camera))
  robot47:
    capabilities:
    - arm
    - camera
    start:
      region: room3
    task:
    - F(room2 & use_camera)
  robot48:
    capabilities:
    - arm
    start:
      region: room5
    task:
    - GF(room2 & pick_up) & GF(room3 & pull_lever)
    - F(room3 & pick_up) & F(room2 & pull_lever)
  robot49:
    capabilities:
    - arm
    - camera
    start:
      region: room3
    task:
    - (!(room2 & pull_lever) U (room3 & pull_lever)) & F(room2 & pull_lever)
  robot50:
    capabilities:
    - scan
    - camera
    start:
      region: room2
    task:
    - F(room4 & use_camera & F(room1 & use_camera))
    - F(room4 & scan)
  robot51:
    capabilities:
    - arm
    start:
      region: room1
    task:
    - (!(room3 & pick_up) U (room2 & pick_up)) & F(room3 & pick_up)
  robot52:
    capabilities:
    - scan
    - camera
    start:
      region: room2
    task:
    - F(room2 & scan) & F(room5 & scan)
    - F(room2 & use_camera & F(room5 & scan))
  robot53:
    capabilities:
    - arm
    start:
      region: room5
    task:
    - GF(room4 & drop_off) & GF(room5 & pick_up)
    - F(room1 & pick_up) & F(room2 & pick_up)
  robot54:
    capabilities:
    - arm
    - camera
    start:
      region: room4
    task:
    - F(room1 & pick_up) & F(room2 & pull_lever)
  robot55:
    capabilities:
    - camera
    start:
      region: room1
    task:
    - F(room1 & use_camera & F(room5 & use_camera))
    - GF(room1 & use_camera) & GF(room3 & use_camera)
  robot56:
    capabilities:
    - scan
    - camera
    start:
      region: room3
    task:
    - F(room4 & scan)
    - F(room5 & use_camera)
  robot57:
    capabilities:
    - arm
    start:
      region: room4
    task:
    - (!(room4 & drop_off) U (room2 & drop_off)) & F(room4 & drop_off)
  robot58:
    capabilities:
    - arm
    - scan
    start:
      region: room3
    task:
    - (!(room2 & drop_off) U (room4 & drop_off)) & F(room2 & drop_off)
  robot59:
    capabilities:
    - scan
    - camera
    start:
      region: room1
    task:
    - (!(room3 & scan) U (room2 & scan)) & F(room3 & scan)
  robot60:
    capabilities:
    - camera
    start:
      region: room1
    task:
    - F(room1 & use_camera)
  robot61:
    capabilities:
    - scan
    start:
      region: room1
    task:
    - F(room3 & scan) & F(room4 & scan)
  robot62:
    capabilities:
    - arm
    - scan
    - camera
    start:
      region: room1
    task:
    - F(room2 & scan) & F(room4 & use_camera)
  robot63:
    capabilities:
    - camera
    start:
      region: room1
    task:
    - GF(room3 & use_camera) & GF(room1 & use_camera)
  robot64:
    capabilities:
    - scan
    start:
      region: room3
    task:
    - F(room5 & scan)
    - F(room3 & scan) & F(room2 & scan)
  robot65:
    capabilities:
    - arm
    start:
      region: room3
    task:
    - (!(room5 & drop_off) U (room3 & drop_off)) & F(room5 & drop_off)
    - GF(room4 & pull_lever) & GF(room1 & drop_off)
  robot66:
    capabilities:
    - scan
    start:
      region: room4
    task:
    - F(room1 & scan) & F(room5 & scan)
    - GF(room2 & scan) & GF(room3 & scan)
  robot67:
    capabilities:
    - scan
    start:
      region: room2
    task:
    - F(room3 & scan & F(room2 & scan))
  robot68:
    capabilities:
    - scan
    start:
      region: room3
    task:
    - F(room4 & scan & F(room5 & scan))
    - F(room3 & scan & F(room2 & scan))
  robot69:
    capabilities:
    - arm
    - scan
    - camera
    start:
      region: room1
    task:
    - (!(room5 & use_camera) U (room1 & use_camera)) & F(room5 & use_camera)
    - F(room1 & pull_lever) & F(room2 & pull_lever)
  robot70:
    capabilities:
    - camera
    start:
      region: room1
    task:
    - F(room3 & use_camera) & F(room5 & use_camera)
  robot71:
    capabilities:
    - arm
    - scan
    - camera
    start:
      region: room4
    task:
    - (!(room3 & scan) U (room5 & scan)) & F(room3 & scan)
  robot72:
    capabilities:
    - camera
    start:
      region: room4
    task:
    - F(room5 & use_camera) & F(room3 & use_camera)
    - F(room4 & use_camera)
  robot73:
    capabilities:
    - arm
    - scan
    - camera
    start:
      region: room4
    task:
    - GF(room4 & pick_up) & GF(room1 & scan)
    - F(room3 & use_camera) & F(room5 & drop_off)
  robot74:
    capabilities:
    - camera
    start:
      region: room2
    task:
    - F(room1 & use_camera & F(room2 & use_camera))
  robot75:
    capabilities:
    - scan
    start:
      region: room1
    task:
    - F(room1 & scan) & F(room5 & scan)
    - GF(room3 & scan) & GF(room5 & scan)
  robot76:
    capabilities:
    - arm
    - scan
    - camera
    start:
      region: room1
    task:
    - F(room3 & drop_off)
    - F(room3 & pull_lever & F(room5 & use_camera))
  robot77:
    capabilities:
    - scan
    - camera
    start:
      region: room1
    task:
    - F(room1 & use_camera) & F(room4 & use_camera)
  robot78:
    capabilities:
    - arm
    - scan
    - camera
    start:
      region: room5
    task:
    - F(room3 & drop_off & F(room4 & scan))
  robot79:
    capabilities:
    - scan
    - camera
    start:
      region: room4
    task:
    - (!(room1 & scan) U (room2 & scan)) & F(room1 & scan)
  robot80:
    capabilities:
    - scan
    - camera
    start:
      region: room2
    task:
    - F(room4 & scan & F(room5 & use_camera))
  robot81:
    capabilities:
    - arm
    - scan
    start:
      region: room1
    task:
    - (!(room2 & drop_off) U (room3 & drop_off)) & F(room2 & drop_off)
    - GF(room1 & pull_lever) & GF(room4 & drop_off)
  robot82:
    capabilities:
    - arm
    - camera
    start:
      region: room4
    task:
    - (!(room1 & pull_lever) U (room4 & pull_lever)) & F(room1 & pull_lever)
    - F(room3 & drop_off)
  robot83:
    capabilities:
    - scan
    - camera
    start:
      region: room5
    task:
    - F(room2 & scan & F(room3 & use_camera))
    - F(room5 & use_camera)
  robot84:
    capabilities:
    - arm
    start:
      region: room3
    task:
    - (!(room5 & pick_up) U (room1 & pick_up)) & F(room5 & pick_up)
    - (!(room3 & drop_off) U (room1 & drop_off)) & F(room3 & drop_off)
  robot85:
    capabilities:
    - camera
    start:
      region: room2
    task:
    - F(room2 & use_camera & F(room5 & use_camera))
  robot86:
    capabilities:
    - scan
    - camera
    start:
      region: room3
    task:
    - F(room1 & use_camera)
    - F(room4 & use_camera & F(room2 & use_camera))
  robot87:
    capabilities:
    - scan
    - camera
    start:
      region: room1
    task:
    - F(room1 & scan) & F(room5 & scan)
  robot88:
    capabilities:
    - scan
    - camera
    start:
      region: room1
    task:
    - F(room3 & scan)
  robot89:
    capabilities:
    - arm
    - scan
    start:
      region: room1
    task:
    - F(room2 & pull_lever)
    - F(room2 & pull_lever) & F(room4 & scan)
  robot90:
    capabilities:
    - scan
    start:
      region: room5
    task:
    - F(room1 & scan & F(room3 & scan))
    - (!(room1 & scan) U (room4 & scan)) & F(room1 & scan)
  robot91:
    capabilities:
    - arm
    - camera
    start:
      region: room1
    task:
    - F(room1 & pull_lever & F(room3 & drop_off))
    - F(room2 & pick_up & F(room3 & drop_off))
  robot92:
    capabilities:
    - scan
    start:
      region: room4
    task:
    - F(room4 & scan) & F(room1 & scan)
    - GF(room5 & scan) & GF(room1 & scan)
  robot93:
    capabilities:
    - arm
    - scan
    - camera
    start:
      region: room2
    task:
    - (!(room1 & pick_up) U (room5 & pick_up)) & F(room1 & pick_up)
  robot94:
    capabilities:
    - arm
    - scan
    - camera
    start:
      region: room3
    task:
    - F(room1 & drop_off & F(room2 & drop_off))
  robot95:
    capabilities:
    - arm
    - scan
    - camera
    start:
      region: room4
    task:
    - GF(room3 & scan) & GF(room2 & use_camera)
  robot96:
    capabilities:
    - scan
    start:
      region: room4
    task:
    - F(room4 & scan & F(room1 & scan))
    - (!(room2 & scan) U (room1 & scan)) & F(room2 & scan)
  robot97:
    capabilities:
    - scan
    - camera
    start:
      region: room2
    task:
    - F(room1 & use_camera & F(room3 & use_camera))
    - GF(room1 & use_camera) & GF(room2 & use_camera)
  robot98:
    capabilities:
    - arm
    - scan
    start:
      region: room4
    task:
    - GF(room5 & scan) & GF(room4 & scan)
  robot99:
    capabilities:
    - arm
    - camera
    start:
      region: room2
    task:
    - F(room1 & pull_lever) & F(room5 & drop_off)
  robot100:
    capabilities:
    - arm
    - camera
    start:
      region: room5
    task:
    - F(room2 & drop_off) & F(room5 & drop_off)
new_task:
  after_steps: 1
  subtasks:
  - GF(room4 & scan)
  - GF(room3 & pick_up)
  - F(room1 & scan & F(room3 & pull_lever))
  - '!use_camera U (room1 & pull_lever)'
  - F(room1 & pick_up)
  - F(room4 & drop_off)
  - GF(room5 & pick_up)
  - GF(room2 & drop_off)
  - F(room5 & drop_off & F(room1 & pull_lever))
  - '!use_camera U (room2 & drop_off)'
