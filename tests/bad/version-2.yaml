# expect: E104 2:10
tiltlab: 2
procedure: bad
steps: [home]
