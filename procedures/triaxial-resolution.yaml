# yaml-language-server: $schema=./tiltlab.schema.json
#
# The main job: the tri-axial resolution of the triad by the IEEE 1293 definition (the largest, over the
# input range, of the smallest input change that gives at least 50 % of the expected output change),
# with the structure of the paper's 8-step process (Zhang et al., IEEE Access 8 (2020),
# DOI 10.1109/ACCESS.2020.2979757, II-D): x and y together (the inner and middle frames stepped
# together, as its step 5), then z (the middle frame stepped, as its step 7). Unlike the paper's own
# poses (procedures/paper-triaxial-8step.yaml), which sit at the centre of its effective ranges where a
# small step gives second-order increments (~1e-10 g, W451), each pose here gives the measured axes a
# first-order increment of a chosen size: a staircase of 5, 8, 12.5 and 20 ug that straddles the 10 ug
# class of the paper's triad (IV), so the report can bracket the resolution from both sides.
#
# The poses (outer = inner = 0) are given by what they must produce (docs/dsl.md, "Poses by target"):
# the middle angle at which the exact increment of the move on stations/paper.yaml (eq. (1) chain,
# gravity-vector output) equals the rung, solved by `tiltlab check` and `tiltlab run` as
#     x, y:  tiltlab region --station procedures/stations/paper.yaml --move "inner=60arcsec,middle=60arcsec" \
#                --axis y --over middle --target 5ug        (8ug, 12.5ug, 20ug; the root above 90 deg)
#     z:     tiltlab region --station procedures/stations/paper.yaml --move "middle=60arcsec" --axis z \
#                --over middle --target 5ug                 (the root just above 0 deg)
# would solve them (`near:` picks the root); `tiltlab check` prints each solved angle.
# At the x, y poses x gets the same rung with the opposite sign (and 0.04 ug of second order); every
# pose lies inside the paper's printed ranges eq. (17) and (18). tests/procedures/test_shipped_procedures.py
# re-derives them. The step is 60 arcsec rather than 2: the increment is g * step * sin(offset from the centre),
# and a larger step reaches 20 ug within 4 deg of the centre, inside the printed ranges.
#
# The dead band: every measure uses `approach: true` (an excursion of 0.2 deg at the frame's max rate
# and back before each repeat re-centres the play, so every repeat is a first step: docs/dsl.md) and
# `design: before-after-back` (a third window after an excursion back to the start pose; the estimate
# after - (w1 * before + w2 * back), the reference interpolated to the after window, cancels a
# linear drift). `tiltlab check` prints each repeat's dead-band
# history and sigma from the station's noise model: 3 sigma of 0.25 ug at a 60 s dwell decides the 5 ug
# and 20 ug rungs with room, and the 8 and 12.5 ug rungs (ratios 0.375 and 0.6 on a 10 ug triad) most
# of the time. Station time: about 50 min (under a second of wall time per minute on the simulator).
#
# bound: 24 ug, 20 % above the top rung; its 1 % floor (0.24 ug) stays below the smallest rung.
tiltlab: 1
procedure: triaxial-resolution
title: Tri-axial resolution, x and y together then z, a staircase of 5 to 20 ug (approach, before-after-back)
station: stations/paper.yaml
params:
  step: 60 arcsec
  bound: 24 ug
  dwell: 60 s
  settle: 5 s
  xy_5ug: {solve: middle, move: {inner: $step, middle: $step}, axis: y, target: 5 ug, near: 91 deg}
  xy_8ug: {solve: middle, move: {inner: $step, middle: $step}, axis: y, target: 8 ug, near: 91 deg}
  xy_12_5ug: {solve: middle, move: {inner: $step, middle: $step}, axis: y, target: 12.5 ug, near: 91 deg}
  xy_20ug: {solve: middle, move: {inner: $step, middle: $step}, axis: y, target: 20 ug, near: 91 deg}
  z_5ug: {solve: middle, move: {middle: $step}, axis: z, target: 5 ug, near: 1 deg}
  z_8ug: {solve: middle, move: {middle: $step}, axis: z, target: 8 ug, near: 1 deg}
  z_12_5ug: {solve: middle, move: {middle: $step}, axis: z, target: 12.5 ug, near: 1 deg}
  z_20ug: {solve: middle, move: {middle: $step}, axis: z, target: 20 ug, near: 1 deg}
interlocks: ["not table.fault"]
steps:
  - start imu
  - move outer to 0 deg, inner to 0 deg
  - move middle to $xy_5ug
  - measure: step inner by $step, middle by $step
    axes: [x, y]
    repeat: 2
    approach: true
    design: before-after-back
    label: x y 5 ug
  - move middle to $xy_8ug
  - measure: step inner by $step, middle by $step
    axes: [x, y]
    repeat: 2
    approach: true
    design: before-after-back
    label: x y 8 ug
  - move middle to $xy_12_5ug
  - measure: step inner by $step, middle by $step
    axes: [x, y]
    repeat: 2
    approach: true
    design: before-after-back
    label: x y 12.5 ug
  - move middle to $xy_20ug
  - measure: step inner by $step, middle by $step
    axes: [x, y]
    repeat: 2
    approach: true
    design: before-after-back
    label: x y 20 ug
  - move middle to $z_5ug
  - measure: step middle by $step
    axes: [z]
    repeat: 2
    approach: true
    design: before-after-back
    label: z 5 ug
  - move middle to $z_8ug
  - measure: step middle by $step
    axes: [z]
    repeat: 2
    approach: true
    design: before-after-back
    label: z 8 ug
  - move middle to $z_12_5ug
  - measure: step middle by $step
    axes: [z]
    repeat: 2
    approach: true
    design: before-after-back
    label: z 12.5 ug
  - move middle to $z_20ug
  - measure: step middle by $step
    axes: [z]
    repeat: 2
    approach: true
    design: before-after-back
    label: z 20 ug
  - home
  - stop imu
