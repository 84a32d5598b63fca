# yaml-language-server: $schema=./tiltlab.schema.json
#
# A staircase of known input increments on the y axis, 2, 5, 8, 12.5 and 20 ug, to bracket the
# resolution of the triad by the IEEE 1293 definition (the largest, over the input range, of the
# smallest input change whose output change is at least 50 % of the expected one).
#
# Why these rungs: the paper's triad is of the 10 ug class (Zhang et al., IEEE Access 8 (2020),
# DOI 10.1109/ACCESS.2020.2979757, IV). After a re-centring of its dead band a step of e changes the
# output by max(0, e - r/2): on a 10 ug triad 2 and 5 ug give nothing, 8 ug 3 ug (ratio 0.375), 12.5 ug
# 7.5 ug (0.6) and 20 ug 15 ug (0.75), so the staircase straddles the class on both sides. Smaller rungs
# (for finer triads) need longer dwells: with this station's drift no dwell makes a 0.25 ug rung
# decidable (tiltlab check says so, W452).
#
# Why a 10 arcsec step: a step of dtheta changes any axis by at most g * dtheta; 10 arcsec gives at most
# 48.5 ug. One step size for every rung keeps the rungs comparable: only the pose changes.
#
# The design: `approach: true` re-centres the dead band's play before each repeat (an excursion of
# 0.2 deg and back at the frame's max rate), so every repeat is a first step after a slew, and
# `design: before-after-back` adds a third window after an excursion back to the start pose: the
# estimate after - (before + back)/2 cancels a linear drift (docs/dsl.md). The dwell, 120 s: the sigma
# of that estimate under the station's noise model (white 2 ug/sqrt(Hz), bias instability, random walk;
# engine/model/noise.py) is near its minimum there, about 0.2 ug, so 3 sigma is below half of every rung.
#
# How the poses were obtained: from the model's inverse on procedures/stations/paper.yaml (eq. (1)
# chain, gravity-vector output), with outer = inner = 0 and the move "middle by 10 arcsec", the middle
# angle at which the exact y increment equals the rung, taking the root just above 90 deg:
#     tiltlab region --station procedures/stations/paper.yaml --move middle=10arcsec --axis y \
#         --over middle --target 2ug          (and 5ug, 8ug, 12.5ug, 20ug)
# i.e. tiltlab.engine.model.gimbal.angle_for_increment(geom, (0, 0, 0), (0, 10", 0), "y", rung, "middle").
# tests/test_procedures.py re-derives every pose and compares it with this file.
#
# bound: 24 ug, 20 % above the top rung: the check still catches a pose that is off (an increment
# beyond the staircase), and its 1 % floor (0.24 ug) stays below the smallest rung.
tiltlab: 1
procedure: resolution-staircase
title: Resolution staircase on y, 2 to 20 ug (poses from the model's inverse; approach, before-after-back)
station: stations/paper.yaml
params: {step: 10 arcsec, bound: 24 ug, dwell: 120 s, settle: 5 s}
interlocks: ["not table.fault"]
steps:
  - start imu
  - move outer to 0 deg, inner to 0 deg
  - move middle to 1.612036757095 rad    # 92.362903 deg
  - measure: step middle by $step
    axes: [y]
    repeat: 2
    approach: true
    design: before-after-back
    label: 2 ug
  - move middle to 1.674088194285 rad    # 95.918188 deg
  - measure: step middle by $step
    axes: [y]
    repeat: 2
    approach: true
    design: before-after-back
    label: 5 ug
  - move middle to 1.736542107055 rad    # 99.496534 deg
  - measure: step middle by $step
    axes: [y]
    repeat: 2
    approach: true
    design: before-after-back
    label: 8 ug
  - move middle to 1.831548722423 rad    # 104.940012 deg
  - measure: step middle by $step
    axes: [y]
    repeat: 2
    approach: true
    design: before-after-back
    label: 12.5 ug
  - move middle to 1.996001320741 rad    # 114.362452 deg
  - measure: step middle by $step
    axes: [y]
    repeat: 2
    approach: true
    design: before-after-back
    label: 20 ug
  - home
  - stop imu
