# Parameters of the wheelrail node in the ROS 2 layout (`--ros-args --params-file
# config/node_params.yaml`). `/**` reaches any node; a key like `/train1/sim1` one node only.
# Names: `ros2 param list`; ranges and meanings: `ros2 param describe NODE NAME`.
/**:
  ros__parameters:
    speed: 62.0            # m/s, target speed (live; the same as speed_cmd)
    rate_factor: 1.0       # -, simulated seconds per wall-clock second; 0 = as fast as possible (live)
    imu:
      sensor:
        enabled: true      # -, the accelerometer's sensor model (live)
        noise_density: 3.0e-3  # m/s^2/sqrt(Hz) (live)
    wheelsets: 1           # -, read-only: set here or with -p at launch
