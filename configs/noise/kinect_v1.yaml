# A noise settings file: `preset` is the base (none, kinect or kinect_heavy) and every other key
# overrides one parameter of depthnav.config.noise.NoiseConfig (units there). Use it wherever a
# preset name goes: --augment, --noise, --sensor-noise.
preset: kinect
axial: 1.0               # Nguyen et al. 2012 axial sigma, 0.0012 + 0.0019 (z - 0.4)^2 m, x this scale
lateral: 1.0             # lateral sigma 0.2 + 0.00875 theta / (pi/2 - theta) px at 140x120, x this scale
disparity_step: 0.125    # px at the native 640 px width (Kinect v1: 1/8 px)
shadow: 1.0              # the projector's shadow: b f (1/z_near - 1/z_far) px beside each edge
shadow_side: right
flying_rate: 0.3         # share of edge pixels that read a mix of both surfaces
hole_rate: 0.001         # holes per pixel (3x3 squares with hole_radius 1)
hole_radius: 1
