laps: 1
max_time_s: 15
arena: {x_m: [-2.5, 2.5], y_m: [-2.5, 2.5], z_max_m: 2.5}
waypoints_m: [[-1.0, 0, 1], [2.3, 0.5, 1]]
