# A short staircase of input increments on the x axis for the resolution tests (tests/test_resolution.py):
# 0.5, 0.9, 1.1 and 2 times the station's 1 ug resolution. At inner = 0 on the paper's chain the x
# reading is sin(inner), so a step of k * 1 urad gives x an increment of k * 1 ug (to 1e-12). Before each
# step the inner frame slews 5 deg out and back: the slew breaks the sensor's stiction and centres its
# dead band, so the step changes the output by max(0, k r - r/2) and the 50 % criterion falls at k = 1.
tiltlab: 1
procedure: staircase-1ug
title: x-axis resolution staircase around 1 ug (test variant, short dwells)
station: ../stations/paper-res1ug.yaml
params: {unit: 1 urad, dwell: 5 s, settle: 2 s, bound: 3 ug}
interlocks: ["not table.fault"]
steps:
  - start imu
  - move outer to 0 deg, middle to 0 deg, inner to 0 deg
  - for: k in [0.5, 0.9, 1.1, 2.0]
    steps:
      - move inner to 5 deg
      - move inner to 0 deg
      - settle 5 s                    # let the slew's ringing die out before the before-window
      - measure: step inner by k * $unit
        axes: [x]
        label: staircase
  - home
