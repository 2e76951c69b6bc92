name: pen
mass_scale: 1.0
size_scale: 1.0
