wheel_rail_sim:
  speed: 55.0
