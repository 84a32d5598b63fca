# expect: E002 2:6
stepsÃ(: ÿş
