# expect: E100 1:1
# nothing here
# at all
