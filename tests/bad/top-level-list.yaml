# expect: E100 2:1
- move inner to 0 deg
- home
