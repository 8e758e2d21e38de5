# A RealSense D435-class depth camera with depth aligned to colour at 640x480, written as ROS's
# camera_calibration writes a calibration (illustrative values of that class of camera, not a
# particular unit's: 55 x 43 degrees). `depthnav generate --camera-info configs/cameras/d435.yaml`
# scales it to 160x120; mount and tilt are --set camera.mount_z=... camera.pitch=...
image_width: 640
image_height: 480
camera_name: d435_depth_aligned
camera_matrix:
  rows: 3
  cols: 3
  data: [615.3, 0.0, 320.6, 0.0, 615.5, 240.2, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [615.3, 0.0, 320.6, 0.0, 0.0, 615.5, 240.2, 0.0, 0.0, 0.0, 1.0, 0.0]
