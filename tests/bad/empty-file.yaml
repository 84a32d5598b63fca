# expect: E100 1:1
