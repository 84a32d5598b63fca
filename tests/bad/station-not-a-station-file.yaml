# expect: E120 4:10
tiltlab: 1
procedure: bad
station: /proc/self/environ
steps: [home]
