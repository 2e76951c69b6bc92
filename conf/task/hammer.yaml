name: hammer
mass_scale: 1.0
size_scale: 1.0
