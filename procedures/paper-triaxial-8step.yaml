# yaml-language-server: $schema=./tiltlab.schema.json
#
# The tri-axial resolution measurement process of Zhang et al., "High Precision Tri-Axial Quartz
# Flexible Accelerometers Resolution Measurement Method Based on Tri-Axial Turntable", IEEE Access 8
# (2020), DOI 10.1109/ACCESS.2020.2979757, section II-D, step for step. The paper ran the whole process three
# times for its Table 5: run this file three times rather than repeating single steps.
#
# `tiltlab check` warns that steps 5 and 7 give their measured axes second-order increments
# (~1e-10 g for 2 arcsec): the poses sit at the centre of the effective ranges (17) and (18), where the
# constraint |df| <= 1 ug holds trivially. That is the paper's process as published; see
# docs/checking.md (W451) and docs/paper-notes.md.
tiltlab: 1
procedure: paper-triaxial-8step
title: Tri-axial resolution, 8-step process (Zhang et al. 2020, II-D)
station: stations/paper.yaml
params: {step: 2 arcsec, bound: 1 ug, dwell: 60 s, settle: 5 s}
interlocks: ["not table.fault", "imu.alive"]
steps:
  - start imu                                       # Step 1: turn on the three-axis turntable and collect data
  - move outer to 0 deg                             # Step 2: rotate the outer frame to 0 deg
  - move inner to 0 deg                             # Step 3: rotate the inner frame to 0 deg
  - move middle to 90 deg                           # Step 4: rotate the middle frame to 90 deg
  - measure: step inner by $step, middle by $step   # Step 5: rotate the inner and the middle frame by 2 arcsec
    axes: [x, y]                                    #   (eq. (17): x and y are measured together)
  - move middle to 0 deg                            # Step 6: rotate the middle frame to 0 deg
  - measure: step middle by $step                   # Step 7: rotate the middle frame by 2 arcsec
    axes: [z]                                       #   (eq. (18): z alone)
  - home                                            # Step 8: reset (and turn off) the three-axis turntable
