# Spatial 3-1 robot: winch points at z = 0, workspace below them inside the prism A1 A2 A3.
name: cdpr31
planar: false
anchors:
  - [0.0, 0.0, 0.0]
  - [20.0, 0.0, 0.0]
  - [10.0, 20.0, 0.0]
